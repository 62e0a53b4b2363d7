"""The fast mode: its settings, its error bounds, and its command-line flag."""

import importlib.util
import json
import pathlib
import sys

import numpy as np
import pytest

from papilio import cli, config, experiments, fast

STUDIES = pathlib.Path(__file__).resolve().parents[1] / "studies"


def _convergence():
    spec = importlib.util.spec_from_file_location("convergence", STUDIES / "convergence.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("convergence", module)  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("preset", ["ooe2009", "swallowtail"])
def test_the_fast_mode_sets_the_step_the_servos_and_the_compiled_path(preset):
    run = fast.apply(config.from_dict({"preset": preset}))
    assert run.flight.dt_s == pytest.approx(2.5e-4)
    assert run.servo.natural_frequency_rad_s == 3000.0
    assert run.optimize.compiled
    assert run.flight.dt_s * run.servo.natural_frequency_rad_s < 2  # the servos' bound
    assert config.from_dict({"preset": preset}).flight.dt_s == pytest.approx(1e-4 / 1.2)


def test_the_fast_mode_stays_within_its_bounds():
    """On the paper's butterfly, whose vacuum bias is ten times the swallowtail's:
    each measure against a quarter of the paper's step, with the same servos."""
    study = _convergence()
    reference = study.Setting(study.REFERENCE_DT_S, fast.FAST_SERVO_RAD_S)
    quick = study.Setting(fast.FAST_DT_S, fast.FAST_SERVO_RAD_S)
    weight = config.from_dict({}).butterfly.total_mass_kg * 9.81
    force = np.linalg.norm(study.held_force("ooe2009", quick)
                           - study.held_force("ooe2009", reference)) / weight
    assert force < fast.BOUNDS["force_error_of_weight"]
    assert abs(study.vacuum_bias("ooe2009", quick)) < fast.BOUNDS["vacuum_bias_of_g"]
    gap = np.linalg.norm(study.track("ooe2009", quick, 0.1)
                         - study.track("ooe2009", reference, 0.1), axis=1).max()
    assert gap * 1e3 < fast.BOUNDS["track_error_mm_0.1s"]
    h_fast, _ = study.cruise_fitness(quick)
    h_reference, _ = study.cruise_fitness(reference)
    assert abs(h_fast / h_reference - 1) < fast.BOUNDS["cruise_H_change"]


def test_fly_fast_records_the_fast_settings(tmp_path):
    out = tmp_path / "run"
    assert cli.main(["fly", "--fast", "--duration", "0.05", "--out", str(out), "--quiet"]) == 0
    run = config.load(out / experiments.CONFIG)
    assert run.flight.dt_s == pytest.approx(fast.FAST_DT_S)
    assert run.servo.natural_frequency_rad_s == fast.FAST_SERVO_RAD_S
    assert json.loads((out / experiments.SUMMARY).read_text())["terminated"] == "time"


def test_fast_and_dt_do_not_mix(tmp_path, capsys):
    code = cli.main(["fly", "--fast", "--dt", "1e-4", "--out", str(tmp_path / "r")])
    assert code == 2
    assert "--fast or --dt" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
