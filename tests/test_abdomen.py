"""The abdomen: a body of its own on a pitch hinge behind the thorax, part of the
paper's body mass."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from papilio import cli
from papilio.config import schema as config
from papilio.physics import aero, model, morphology

ABDOMEN_KG = 0.1127e-3
"""A monarch's abdomen share of its body (0.109 of 0.258 g) of the paper's 0.266 g."""


@pytest.fixture(scope="module")
def with_abdomen():
    params = dataclasses.replace(morphology.preset("ooe2009"), abdomen_mass_kg=ABDOMEN_KG)
    return model.build(params)


def test_the_abdomen_keeps_the_papers_total_mass(with_abdomen):
    m = with_abdomen.model
    params = with_abdomen.butterfly
    assert m.body_subtreemass[m.body(model.BODY).id] == pytest.approx(0.319e-3, rel=1e-12)
    assert m.body_mass[m.body(model.ABDOMEN).id] == pytest.approx(ABDOMEN_KG, rel=1e-12)
    assert m.body_mass[m.body(model.BODY).id] == pytest.approx(
        params.body_mass_kg - ABDOMEN_KG, rel=1e-12)


def test_the_abdomen_hinges_behind_the_thorax_within_its_range(with_abdomen):
    m = with_abdomen.model
    params = with_abdomen.butterfly
    abdomen = m.body(model.ABDOMEN)
    np.testing.assert_allclose(m.body_pos[abdomen.id], [params.abdomen_hinge_m, 0, 0])
    joint = m.joint(model.ABDOMEN)
    np.testing.assert_allclose(joint.range, params.abdomen_range_rad)
    assert m.nu == 5 and m.actuator(model.ABDOMEN).trnid[0] == joint.id
    # its centre of mass lies behind the hinge, on the long axis
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    behind = data.xipos[abdomen.id] - data.xpos[abdomen.id]
    assert behind[0] < -0.002 and abs(behind[1]) < 1e-12


def test_the_split_body_has_the_panels_the_counts_say(with_abdomen):
    data = mujoco.MjData(with_abdomen.model)
    panels = aero.panel_forces(with_abdomen.model, data)
    counts = np.bincount(panels.body, minlength=with_abdomen.model.nbody)
    wing, body = morphology.panel_counts(with_abdomen.butterfly)
    m = with_abdomen.model
    thorax, abdomen = counts[m.body(model.BODY).id], counts[m.body(model.ABDOMEN).id]
    assert thorax + abdomen == body and thorax > 0 and abdomen > 0
    assert counts[m.body(model.WINGS[0]).id] == wing
    # the two meshes together enclose the one body's volume, to the discs at the cut
    whole = morphology.body_mesh(with_abdomen.butterfly)
    parts = morphology.split_body_meshes(with_abdomen.butterfly)
    volume = [_volume(*mesh) for mesh in parts]
    assert sum(volume) == pytest.approx(_volume(*whole), rel=0.02)


def _volume(vertices, faces):
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6)


def test_no_abdomen_leaves_the_papers_model_as_it_was():
    m = model.build(morphology.preset("ooe2009")).model
    assert m.nu == 4 and (m.body_mass > 0).sum() == 3  # three rigid bodies; the looks weigh 0
    assert m.nbody == 8
    with pytest.raises(KeyError):
        m.body(model.ABDOMEN)


@pytest.mark.parametrize("table, message", [
    ({"abdomen_mass_kg": 0.3e-3}, "butterfly.abdomen_mass_kg must be in (0, butterfly.body"),
    ({"abdomen_mass_kg": -1e-4}, "butterfly.abdomen_mass_kg must be a number >= 0"),
    ({"abdomen_mass_kg": 1e-4, "abdomen_hinge_m": 0.05},
     "butterfly.abdomen_hinge_m must lie strictly between the body's tips"),
    ({"abdomen_range_deg": [20, -20]}, "butterfly.abdomen_range_deg must be [low, high]"),
])
def test_a_bad_abdomen_is_refused_by_name(tmp_path, capsys, table, message):
    path = tmp_path / "bad.toml"
    lines = "\n".join(f"{key} = {value!r}".replace("'", '"') for key, value in table.items())
    path.write_text("[butterfly]\n" + lines + "\n")
    out = tmp_path / "out"
    assert cli.main(["fly", "--config", str(path), "--out", str(out), "--quiet"]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_a_held_abdomen_flies_in_both_paths_alike():
    run_config = config.from_dict({"preset": "swallowtail", "butterfly": {
        "abdomen_mass_kg": ABDOMEN_KG}, "flight": {"duration_s": 0.2}})
    from papilio.compiled import drive
    from papilio.config import factory
    butterfly, curve = factory.build(run_config)
    python = factory.flights_of(run_config, butterfly, curve).run(1)
    compiled = drive.CompiledFlights(factory.flights_of(run_config, butterfly, curve)).run(n=1)
    np.testing.assert_allclose(compiled.final_com_m, python.final_com_m, atol=1e-9)
    abdomen = butterfly.model.joint(model.ABDOMEN).qposadr[0]
    assert abs(python.qpos[0][-1, abdomen]) < math.radians(2)


def test_an_mlp_output_moves_the_abdomen_within_its_range():
    run_config = config.from_dict({"preset": "swallowtail", "butterfly": {
        "abdomen_mass_kg": ABDOMEN_KG}, "flight": {"duration_s": 0.05},
        "controller": {"kind": "mlp", "hidden": [2], "outputs": ["feathering", "abdomen"]}})
    from papilio.config import factory
    butterfly, curve = factory.build(run_config)
    weights = np.zeros(run_config.controller.nweight)
    weights[-1] = 5.0  # the abdomen output's bias: tanh saturates at its high end
    controller = factory.controller_of(run_config, weights)
    record = factory.flights_of(run_config, butterfly, curve).run(1, controller)
    angle = record.qpos[0][-1, butterfly.model.joint(model.ABDOMEN).qposadr[0]]
    high = run_config.butterfly.abdomen_range_rad[1]
    assert high * 0.95 < angle <= high + 1e-3  # the servo holds the top of the range
    # tail up: the abdomen's centre of mass rises above the thorax's long axis
    data = mujoco.MjData(butterfly.model)
    data.qpos[:] = record.qpos[0][-1]
    mujoco.mj_kinematics(butterfly.model, data)
    body, abdomen = butterfly.model.body(model.BODY).id, butterfly.model.body(model.ABDOMEN).id
    up = data.xmat[body].reshape(3, 3)[:, 2]
    assert (data.xipos[abdomen] - data.xpos[body]) @ up > 0


def test_an_abdomen_output_needs_an_abdomen():
    with pytest.raises(config.ConfigError, match="'abdomen' needs a butterfly with an abdomen"):
        config.from_dict({"preset": "swallowtail", "controller": {
            "kind": "mlp", "outputs": ["feathering", "abdomen"]}})


def test_the_compiled_drive_moves_the_abdomen_as_the_python_path_does():
    run_config = config.from_dict({"preset": "swallowtail", "butterfly": {
        "abdomen_mass_kg": ABDOMEN_KG}, "flight": {"duration_s": 0.3},
        "controller": {"kind": "mlp", "hidden": [4],
                       "outputs": ["feathering", "flap_amplitude", "abdomen"]}})
    from papilio.compiled import drive
    from papilio.config import factory
    butterfly, curve = factory.build(run_config)
    weights = np.random.default_rng(3).normal(0, 0.5, run_config.controller.nweight)
    python = factory.flights_of(run_config, butterfly, curve).run(
        1, factory.controller_of(run_config, weights))
    flights = factory.flights_of(run_config, butterfly, curve)
    compiled = drive.CompiledFlights(flights, run_config.controller).run(weights[None])
    abdomen = butterfly.model.joint(model.ABDOMEN).qposadr[0]
    assert np.ptp(python.qpos[0][:, abdomen]) > math.radians(1)  # it moves
    np.testing.assert_allclose(compiled.final_com_m, python.final_com_m, atol=1e-7)
    assert compiled.final_pitch_rad[0] == pytest.approx(python.final_pitch_rad[0], abs=1e-6)


def test_the_drive_refuses_an_abdomen_output_without_its_servo():
    from papilio.compiled import drive
    from papilio.config import factory
    run_config = config.from_dict({"preset": "swallowtail", "butterfly": {
        "abdomen_mass_kg": ABDOMEN_KG}, "controller": {
            "kind": "mlp", "hidden": [2], "outputs": ["feathering", "abdomen"]}})
    butterfly, curve = factory.build(run_config)
    settings = drive.plugin_config(butterfly, curve, run_config.flight, run_config.controller,
                                   np.zeros(run_config.controller.nweight))
    settings.pop("abdomen")
    with pytest.raises(drive.DriveError, match="'abdomen' needs the abdomen's servo"):
        drive.with_drive(butterfly, settings)
