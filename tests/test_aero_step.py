"""papilio.aero's two corrections of semi-implicit Euler (the fast mode's): the
midpoint pose against the numpy reference, the momentum hold against momentum
conservation."""

import dataclasses

import mujoco
import numpy as np
import pytest

from papilio.config import schema as config, fast
from papilio.config import factory
from papilio.flight.flights import Flights
from papilio.physics import aero, aero_reference
from papilio.physics import model as butterfly_model

from test_aero import BOX_PLATE, _random_states, plate_xml


@pytest.mark.parametrize("force_model", ["eq1", "quasisteady"])
def test_the_midpoint_pose_matches_the_reference_on_random_states(force_model):
    butterfly = butterfly_model.build(
        aero_params=aero.AeroParams(model=force_model, pose="midpoint"),
        timestep_s=fast.FAST_DT_S)
    model = butterfly.model
    data = mujoco.MjData(model)
    table = aero_reference.panel_table(model)
    tolerance = 1e-12 if force_model == "eq1" else 1e-11
    moved = 0.0
    for i, _ in enumerate(_random_states(model, data, seed=11)):
        if i % 5 == 0:  # spinning at hundreds of rad/s: half a step turns over 0.1 rad
            data.qvel[3:] *= 15
        panels = aero.panel_forces(model, data)  # runs mj_forward
        reference = aero_reference.forces(model, data, table, force_model=force_model,
                                          back_s=fast.FAST_DT_S / 2)
        step_pose = aero_reference.forces(model, data, table, force_model=force_model)
        scale = np.abs(reference.qfrc).max()
        np.testing.assert_allclose(data.qfrc_passive - data.qfrc_damper, reference.qfrc,
                                   rtol=0, atol=tolerance * scale)
        np.testing.assert_allclose(panels.force, reference.force, rtol=0,
                                   atol=tolerance * np.abs(reference.force).max())
        np.testing.assert_allclose(panels.centroid, reference.centroid, rtol=0, atol=1e-15)
        np.testing.assert_allclose(panels.normal, reference.normal, rtol=0, atol=1e-14)
        moved = max(moved, np.abs(reference.qfrc - step_pose.qfrc).max() / scale)
    assert moved > 1e-3  # half a step of these motions changes the force


def test_the_step_pose_is_the_default():
    assert "pose" not in aero.AeroParams().plugin_config()
    assert aero.AeroParams(pose="midpoint").plugin_config()["pose"] == "midpoint"


def _vacuum_departure(momentum: bool) -> float:
    run = config.from_dict({"aero": {"rho_kg_m3": 1e-12, "momentum": momentum},
                            "servo": {"natural_frequency_rad_s": fast.FAST_SERVO_RAD_S},
                            "flight": {"dt_s": fast.FAST_DT_S, "duration_s": 0.3,
                                       "record_dt_s": 1e-3, "altitude_limit_m": 1e9}})
    butterfly, curve = factory.build(run)
    record = Flights(butterfly, curve, run.flight, nthread=1).run(1)
    from papilio.flight import analysis
    return analysis.free_fall_departure(butterfly.model, record.qpos[0], 1e-3)


def test_the_momentum_hold_makes_flapping_in_vacuum_fall_freely():
    """Without air, the butterfly's centre of mass must fall at g; Euler's step
    pulls it down by 1.5 % of g at the fast mode's step, the hold by 4e-5."""
    assert _vacuum_departure(momentum=False) < -0.01
    assert abs(_vacuum_departure(momentum=True)) < 1e-4


def test_a_rigid_body_needs_no_momentum_correction():
    """A lone plate (its centre of mass at its origin) keeps its momentum under Euler
    already: with the hold on it falls as with it off, to rounding."""
    states = []
    for config_ in ("", '<config key="momentum" value="on"/>'):
        model = mujoco.MjModel.from_xml_string(plate_xml(BOX_PLATE, config=config_,
                                                         pose='euler="0 0.4 0"'))
        data = mujoco.MjData(model)
        data.qvel[:] = [0.3, 0, -0.5, 0, 0, 0]
        for _ in range(2000):
            mujoco.mj_step(model, data)
        states.append(np.concatenate([data.qpos, data.qvel]))
    np.testing.assert_allclose(states[1], states[0], rtol=0, atol=1e-12)
    assert abs(states[0][9]) > 0.1  # it fell, and turned into the wind


def _flight_state(model, data):
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, data, state, full)
    return state


def test_the_hold_redoes_a_step_computed_twice_and_a_state_set_in_between():
    """mj_forward between two steps, or a velocity set after one at the start (as a
    flight's start does), changes nothing: the hold redoes that step's numbers."""
    butterfly, _ = factory.build(fast.apply(config.from_dict({})))
    model = butterfly.model
    finals = []
    for prelude in ("none", "forward mid-flight", "forward at rest"):
        data = mujoco.MjData(model)
        data.qvel[:3] = [1.0, 0.0, 0.3]
        if prelude == "forward at rest":
            data.qvel[:3] = 0
            mujoco.mj_forward(model, data)
            data.qvel[:3] = [1.0, 0.0, 0.3]
        for step in range(200):
            data.ctrl[butterfly.flap_ctrl] = 0.8 * np.sin(2 * np.pi * 10 * data.time)  # flaps
            if step == 100 and prelude == "forward mid-flight":
                mujoco.mj_forward(model, data)
            mujoco.mj_step(model, data)
        finals.append(_flight_state(model, data))
    assert np.isfinite(finals[0]).all()
    np.testing.assert_array_equal(finals[1], finals[0])
    np.testing.assert_array_equal(finals[2], finals[0])


def test_the_hold_travels_with_the_state_through_rollouts():
    """Two rollouts from one start, and one rollout in two halves, end in the same bits."""
    from mujoco import rollout
    run = fast.apply(config.from_dict({"flight": {"duration_s": 0.1}}))
    butterfly, curve = factory.build(run)
    flights = Flights(butterfly, curve, run.flight, nthread=1)
    state, control = flights.rollout_inputs()
    model = butterfly.model
    whole, _ = rollout.rollout(model, mujoco.MjData(model), state[None], control)
    half = control.shape[1] // 2
    first, _ = rollout.rollout(model, mujoco.MjData(model), state[None], control[:, :half])
    second, _ = rollout.rollout(model, mujoco.MjData(model), first[:, -1], control[:, half:])
    np.testing.assert_array_equal(second[0, -1], whole[0, -1])


@pytest.mark.parametrize("key, value, message", [
    ("pose", "centre", "config 'pose' must be step or midpoint, got 'centre'"),
    ("momentum", "yes", "config 'momentum' must be on or off"),
])
def test_bad_config_values_are_refused(key, value, message):
    with pytest.raises(ValueError, match=message):
        mujoco.MjModel.from_xml_string(plate_xml(
            BOX_PLATE, config=f'<config key="{key}" value="{value}"/>'))


def test_the_hold_needs_a_free_tree_and_a_one_stage_integrator():
    hold = '<config key="momentum" value="on"/>'
    welded = plate_xml(BOX_PLATE, config=hold).replace("<freejoint/>", "")
    with pytest.raises(ValueError, match="in one tree whose root has a free joint"):
        mujoco.MjData(mujoco.MjModel.from_xml_string(welded))
    rk4 = plate_xml(BOX_PLATE, config=hold).replace('timestep="1e-3"',
                                                   'timestep="1e-3" integrator="RK4"')
    with pytest.raises(ValueError, match="momentum needs a one-stage integrator"):
        mujoco.MjData(mujoco.MjModel.from_xml_string(rk4))


@pytest.mark.parametrize("field, value, message", [
    ("pose", "centre", "aero.pose must be one of step, midpoint, got 'centre'"),
    ("momentum", 1, "aero.momentum must be true or false, got 1"),
])
def test_bad_params_name_the_key(field, value, message):
    with pytest.raises(aero.AeroError, match=message):
        dataclasses.replace(aero.AeroParams(), **{field: value}).validate()
    with pytest.raises(config.ConfigError, match=message.split(",")[0]):
        config.from_dict({"aero": {field: value}})
