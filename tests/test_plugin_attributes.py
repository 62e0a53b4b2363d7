"""The compiled plugins' config attributes against the Python config writers.

Every key that papilio.aero.AeroParams.plugin_config (with papilio.wind's
fields) or papilio.drive.plugin_config / external writes must be an attribute
the plugin declares to MuJoCo, and every declared attribute must be one that a
writer can write (or one kept for hosts and tests, named here).
"""

import dataclasses
import pathlib
import re

import numpy as np
import pytest

from papilio import _native
from papilio.compiled import drive
from papilio.config import factory
from papilio.config import schema as config
from papilio.control import controllers
from papilio.flight import course
from papilio.physics import aero, wind
from papilio.tasks import fitness

CSRC = pathlib.Path(__file__).resolve().parents[1] / "csrc"
AERO_ONLY_IN_C = {"loops"}
"""Set by hand (tests, benchmarks): which build of the panel loops runs."""


def _aero_configs():
    gust = wind.GustParams(kind="1-cos", start_s=0.1, duration_s=0.2, velocity_m_s=(0, 0, 1))
    turbulence = wind.TurbulenceParams(sigma_m_s=0.2, length_scale_m=0.5)
    shear = wind.ShearParams(velocity_m_s=(0.5, 0, 0))
    yield aero.AeroParams()
    yield aero.AeroParams(model="quasisteady", rotational=True, added_mass=True, chord_m=0.02,
                          pose="midpoint", momentum=True, gust=gust, turbulence=turbulence,
                          shear=shear)
    yield aero.AeroParams(model="quasisteady", elements="strips", strips=8)


def _drive_configs():
    run_config = config.from_dict({})
    butterfly, curve = factory.build(run_config)
    flight = dataclasses.replace(run_config.flight, stroke_amplitude_rate_per_s=2.0)
    yield drive.plugin_config(butterfly, curve, flight)
    paper = controllers.ControllerParams()
    yield drive.plugin_config(butterfly, curve, flight, paper, np.zeros(paper.nweight),
                              "corrected")
    mlp = controllers.ControllerParams(
            kind="mlp", hidden=(4,), mirror=True,
            inputs=("pitch", "altitude", "target_forward"),
            outputs=("feathering", "flap_offset", "flap_amplitude"))
    points = course.Course(targets_m=((0.5, 0.0, 0.0),), radius_m=0.1)
    cruise = fitness.CruiseParams(course_tolerance_m=0.1)
    yield drive.plugin_config(butterfly, curve, flight, mlp, np.zeros(mlp.nweight), "cruise",
                              cruise, points)
    yield drive.external(drive.plugin_config(butterfly, curve, flight), mlp)
    moving = dataclasses.replace(points, interval_s=0.02)  # the follow task's two sources
    yield drive.plugin_config(butterfly, curve, flight, mlp, np.zeros(mlp.nweight), "follow",
                              course_=moving)
    yield drive.plugin_config(butterfly, curve, flight, mlp, np.zeros(mlp.nweight), "follow",
                              course_=moving, target_body=drive.TARGET_BODY)
    with_abdomen = config.from_dict({"preset": "swallowtail", "butterfly": {
        "abdomen_mass_kg": 1e-4}})
    butterfly, curve = factory.build(with_abdomen)
    yield drive.plugin_config(butterfly, curve, with_abdomen.flight)


def _declared_in_source(path: pathlib.Path) -> set[str]:
    """The names in the source's kAttributes array."""
    text = path.read_text()
    block = re.search(r"kAttributes\[\] = \{(.*?)\};", text, re.S).group(1)
    return set(re.findall(r'"([a-z_0-9]+)"', block))


@pytest.mark.parametrize("plugin, source", [(aero.PLUGIN_NAME, "aero/plugin.c"),
                                            (drive.PLUGIN_NAME, "drive/plugin.c")])
def test_the_library_declares_the_attributes_of_its_sources(plugin, source):
    declared = _native.attributes(plugin)
    assert len(set(declared)) == len(declared)
    assert set(declared) == _declared_in_source(CSRC / source)


def test_aero_writes_exactly_the_declared_attributes():
    declared = set(_native.attributes(aero.PLUGIN_NAME))
    written = set()
    for params in _aero_configs():
        params.validate()
        written |= set(params.plugin_config())
    assert written <= declared, written - declared
    assert declared - written == AERO_ONLY_IN_C


def test_drive_writes_exactly_the_declared_attributes():
    declared = set(_native.attributes(drive.PLUGIN_NAME))
    written = set()
    for config_ in _drive_configs():
        written |= set(config_)
    assert written <= declared, written - declared
    assert declared == written


@pytest.mark.parametrize("plugin, folder", [(aero.PLUGIN_NAME, "aero"),
                                            (drive.PLUGIN_NAME, "drive")])
def test_each_attribute_has_a_row_in_its_plugins_readme(plugin, folder):
    readme = (CSRC / folder / "README.md").read_text()
    rows = set(re.findall(r"^\| `([a-z_0-9]+)` \|", readme, re.M))
    assert rows == set(_native.attributes(plugin))
