"""papilio.drive, the compiled wing drive and network, against the Python path."""

import dataclasses
import json
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from mujoco import batch as mjbatch

from papilio import _native
from papilio.compiled import drive
from papilio.config import schema as config
from papilio.config import factory
from papilio.control import controllers, networks, signals
from papilio.experiments import evaluation
from papilio.flight import kinematics
from papilio.flight.flights import Flights
from papilio.flight.params import COMMAND_SHAPES, FlightParams
from papilio.flight.record import DISCARD
from papilio.flight.stroke import FlapModulation, feathering_commands, sides
from papilio.physics import flapping, model
from papilio.tasks import fitness

SHORT = FlightParams(duration_s=0.3)


def _python_and_compiled(run_config, weights=None, fitness_name="literal", n=1):
    butterfly, curve = factory.build(run_config)
    flights = Flights(butterfly, curve, run_config.flight, nthread=1)
    score = fitness.make(fitness_name, run_config.flight, run_config.cruise,
                         run_config.butterfly.total_mass_kg)
    network = None
    if weights is not None:
        n = len(weights)
        network = controllers.make(run_config.controller, weights,
                                   butterfly.butterfly.feather_range_rad)
    python = flights.run(n, network, score=score, sink=DISCARD, power=True)
    compiled = drive.CompiledFlights(flights, run_config.controller if weights is not None
                                     else None, fitness_name, run_config.cruise, nthread=1)
    return python, compiled.run(weights, n=n)


def _cruise():
    """The 2026-12-14 cruise network and its config: its stroke's modulation is not
    rate-limited and it swings its feathering, which these tests of the two paths' each
    command need (the shipped cruise limits its stroke's rates)."""
    folder = networks.resolve("cruise_2026_12_14")
    weights = np.array(json.loads((folder / "best_weights.json").read_text())["weights"])
    return config.load(folder / "config.toml"), weights


def test_the_weights_offset_is_the_one_python_reads():
    assert _native.library().papilio_drive_weights_offset() == drive.WEIGHTS


def test_python_reads_the_state_layout_and_the_statuses_from_the_compiled_plugin():
    slots = _native.drive_state_slots()
    assert drive.STATE_SLOTS == slots
    # the named slots tile plugin_state up to the weights, in order
    ends = [offset + size for offset, size in slots.values()]
    assert [offset for offset, _ in slots.values()] == [0] + ends[:-1]
    assert ends[-1] == drive.WEIGHTS
    for name, (offset, size) in slots.items():
        expected = offset if size == 1 else slice(offset, offset + size)
        assert getattr(drive, name.upper()) == expected, name
    names = _native.drive_status_names()
    assert names == ("flying", "left_band", "non_finite", "too_fast", "complete")
    assert [(member.name, member.value) for member in drive.Status] == [
            (name.upper(), code) for code, name in enumerate(names)]
    assert set(drive.STATUS_REASONS) == set(drive.Status)


@pytest.mark.parametrize("keyframes", ["flapping_ooe2009.csv", "flapping_swallowtail.csv"])
def test_flapping_commands_have_the_python_paths_bits(butterfly, keyframes):
    curve = flapping.FlappingCurve.from_csv(keyframes, 10.0)
    flight = FlightParams()
    compiled = drive.with_drive(butterfly, drive.plugin_config(butterfly, curve, flight))
    data = mujoco.MjData(compiled.model)
    time = np.arange(0, 2500) * flight.dt_s  # two wingbeats and a bit, every step
    got = drive.curve_commands(compiled.model, data, time)
    angle, rate, acceleration = curve.angle(time), curve.rate(time), curve.acceleration(time)
    np.testing.assert_array_equal(got[:, 0], angle)
    np.testing.assert_array_equal(got[:, 1], rate)
    np.testing.assert_array_equal(got[:, 2], acceleration)
    np.testing.assert_array_equal(got[:, 3], butterfly.servo.feedforward(angle, rate,
                                                                         acceleration))


def test_a_fine_keyframe_table_has_the_python_paths_bits_too(butterfly):
    phase, angle = flapping.stroke_keyframes(0.4, -1.0, 1.2, per_stroke=200)  # 400 keyframes
    curve = flapping.FlappingCurve(phase, angle, 10.0)
    flight = FlightParams()
    compiled = drive.with_drive(butterfly, drive.plugin_config(butterfly, curve, flight))
    time = np.arange(0, 1300) * flight.dt_s
    got = drive.curve_commands(compiled.model, mujoco.MjData(compiled.model), time)
    np.testing.assert_array_equal(got[:, 0], curve.angle(time))
    np.testing.assert_array_equal(got[:, 2], curve.acceleration(time))


def test_the_state_offsets_are_the_ones_the_plugin_writes():
    run_config = config.from_dict({"flight": {"duration_s": 0.05}})
    butterfly, curve = factory.build(run_config)
    flights = Flights(butterfly, curve, run_config.flight, nthread=1)
    compiled = drive.CompiledFlights(flights, controllers.ControllerParams(), "literal")
    record = compiled.run(np.zeros((1, 25)))  # feathering at mid-range: (-5 + 20) / 2 deg
    m = compiled.butterfly.model
    sim_state = drive.state_slice(m)
    data = mujoco.MjData(m)
    data.qpos[:], data.qvel[:] = flights.initial_qpos(), flights.initial_qvel()
    data.plugin_state[sim_state.start + drive.WEIGHTS:sim_state.stop] = 0
    mujoco.mj_forward(m, data)
    row = data.plugin_state[sim_state]
    np.testing.assert_allclose(row[drive.COM0], flights.com(flights.initial_qpos()),
                               atol=1e-15)
    assert row[drive.FEATHER] == pytest.approx(np.radians(7.5))
    assert row[drive.STEPS] == 0 and row[drive.STATUS] == 0
    assert record.steps[0] == 600 and record.final_com_m.shape == (1, 3)
    assert record.final_pitch_rad[0] != 0


def test_a_flapping_only_flight_is_bit_identical():
    run_config = config.from_dict({"flight": {"duration_s": 1.0}})
    python, compiled = _python_and_compiled(run_config)
    np.testing.assert_array_equal(compiled.final_com_m, python.final_com_m)
    np.testing.assert_array_equal(compiled.final_pitch_rad, python.final_pitch_rad)
    assert compiled.steps.tolist() == python.steps.tolist() == [12000]
    assert compiled.terminated == python.terminated == ["time"]
    # the sums only in their order of addition
    np.testing.assert_allclose(compiled.score, python.score, rtol=1e-12)
    np.testing.assert_allclose(compiled.positive_work_j, python.positive_work_j, rtol=1e-12)
    np.testing.assert_allclose(compiled.net_work_j, python.net_work_j, rtol=1e-12)


def test_compiled_flights_that_blow_up_end_on_the_warning_and_stable_ones_fly_on():
    """Servos far too stiff for the step (the largest servo.natural_frequency_rad_s
    allowed, 1e6 rad/s) blow every flight up within 4 steps: each ends as a numerical
    failure on MuJoCo's warning; the same flights with the default servos fly their
    whole time."""
    table = {"flight": {"duration_s": 0.3}}
    for servo, ending in ((1e6, "numerical_failure"), (None, "time")):
        run = config.from_dict({**table, **({"servo": {"natural_frequency_rad_s": servo}}
                                            if servo else {})})
        butterfly, curve = factory.build(run)
        flights = Flights(butterfly, curve, run.flight, nthread=1)
        record = drive.CompiledFlights(flights, nthread=1).run(n=3)
        assert record.terminated == [ending] * 3
        if servo:
            assert record.failure == ["MuJoCo warning"] * 3 and record.steps.max() <= 4
        else:
            assert record.steps.tolist() == [run.flight.nstep] * 3


def test_the_papers_network_flies_as_in_python():
    run_config = dataclasses.replace(config.from_dict({}), flight=SHORT)
    weights = np.random.default_rng(3).uniform(-2, 2, (3, 25))
    python, compiled = _python_and_compiled(run_config, weights)
    # the network's sums and tanh differ from numpy's in the last bits
    np.testing.assert_allclose(compiled.final_com_m, python.final_com_m, atol=1e-9)
    assert compiled.steps.tolist() == python.steps.tolist()
    assert compiled.terminated == python.terminated
    np.testing.assert_allclose(compiled.score, python.score, rtol=1e-9)
    np.testing.assert_allclose(compiled.positive_work_j, python.positive_work_j, rtol=1e-9)
    np.testing.assert_allclose(compiled.net_work_j, python.net_work_j, rtol=1e-9)


@pytest.mark.parametrize("shape", COMMAND_SHAPES)
def test_the_cruise_network_flies_ten_seconds_as_in_python(shape):
    run_config, weights = _cruise()
    run_config = dataclasses.replace(run_config, flight=dataclasses.replace(
        run_config.flight, command_shape=shape))
    python, compiled = _python_and_compiled(run_config, weights[None], "cruise")
    assert compiled.terminated == python.terminated == ["time"]
    np.testing.assert_allclose(compiled.final_com_m, python.final_com_m, atol=1e-9)
    score = fitness.make("cruise", run_config.flight, run_config.cruise,
                         run_config.butterfly.total_mass_kg)
    np.testing.assert_allclose(score.flight_fitness(compiled), score.flight_fitness(python),
                               rtol=1e-9)


HELD = {"command_shape": "hold"}
"""The random networks below were measured with their feathering commands held (the
preset's default before it ramped them)."""


@pytest.mark.parametrize("shape", COMMAND_SHAPES)
def test_the_feathering_commands_are_the_python_paths_and_linear_ones_never_step(shape):
    """Every step's feathering servo command of papilio.drive, recorded over the cruise's
    first 0.1 s, is the Python path's of the same network commands (the record's, one per
    control period); held, the command jumps by the network's whole change at each period,
    ramped, its target moves by at most 1/12 of it per step, and only its feed-forward's
    rate changes at the periods' starts."""
    run_config, weights = _cruise()
    run_config = dataclasses.replace(run_config, flight=dataclasses.replace(
        run_config.flight, duration_s=0.1, command_shape=shape))
    butterfly, curve = factory.build(run_config)
    flights = Flights(butterfly, curve, run_config.flight, nthread=1)
    network = controllers.make(run_config.controller, weights,
                               butterfly.butterfly.feather_range_rad)
    record = flights.run(1, network)
    standalone = drive.standalone(butterfly, curve, run_config, weights).model
    sim = mjbatch.Batch(standalone, nsim=1, nthread=1)
    sim.reset()
    sim.bind("qpos")[:], sim.bind("qvel")[:] = flights.initial_qpos(), flights.initial_qvel()
    sim.forward()
    nstep, steps = run_config.flight.nstep, flights.control_steps
    ctrl = sim.rollout(nstep, record=("ctrl",))["ctrl"][0][:, butterfly.feather_ctrl]
    commands = record.feather_target_rad[0, 1:]  # those of each control period, in order
    starts = np.concatenate([np.zeros((1, 2)), commands[:-1]])
    expected = np.concatenate([feathering_commands(
        starts[j, None], commands[j, None], 0, steps, steps, run_config.flight.dt_s,
        butterfly.servo, shape)[0] for j in range(len(commands))])
    np.testing.assert_allclose(ctrl, expected, rtol=0, atol=1e-12)
    change = np.abs(np.diff(commands, axis=0)).max()
    assert change > np.radians(5)  # the network moves its feathering
    jumps = np.abs(np.diff(ctrl, axis=0)).max()
    if shape == "hold":
        assert jumps == pytest.approx(change, rel=1e-9)
    else:
        feedforward = 2 * butterfly.servo.damping_ratio / butterfly.servo.natural_frequency_rad_s
        rate = np.repeat((commands - starts) / run_config.flight.control_dt_s, steps, axis=0)
        target = ctrl - feedforward * rate
        assert np.abs(np.diff(target, axis=0)).max() <= change / steps * (1 + 1e-9)
        assert jumps < 0.3 * change


def _per_side():
    """A swallowtail whose mlp sees roll and the body rates and sets each wing."""
    run_config = config.from_dict({"preset": "swallowtail", "flight": HELD, "controller": {
        "kind": "mlp", "hidden": [6], "inputs": ["pitch", "roll", "altitude", "roll_rate",
                                                  "yaw_rate", "pitch_rate", "flap_state"],
        "outputs": ["feathering_left", "feathering_right", "flap_offset_left",
                    "flap_offset_right", "flap_amplitude_left", "flap_amplitude_right"]}})
    weights = np.random.default_rng(5).normal(0, 0.5, run_config.controller.nweight)
    return run_config, weights


def _mirrored(flap=True):
    """A swallowtail whose mlp sets each wing from its own pass, the right one on
    the mirror image of the state (which sees the right wing's flap angle)."""
    run_config = config.from_dict({"preset": "swallowtail", "flight": HELD, "controller": {
        "kind": "mlp", "hidden": [6], "mirror": True,
        "inputs": ["pitch", "roll", "altitude", "roll_rate", "yaw_rate", "pitch_rate",
                   "flap_state"] + (["flap"] if flap else []),
        "outputs": ["feathering", "flap_offset", "flap_amplitude"]}})
    weights = np.random.default_rng(6).normal(0, 0.5, run_config.controller.nweight)
    return run_config, weights


@pytest.mark.parametrize("network", [_cruise, _per_side, _mirrored])
def test_network_outputs_match_the_controller_on_the_same_state(network):
    run_config, weights = network()
    butterfly, curve = factory.build(run_config)
    flights = Flights(butterfly, curve, run_config.flight, nthread=1)
    compiled = drive.CompiledFlights(flights, run_config.controller, "none")
    m = compiled.butterfly.model
    data = mujoco.MjData(m)
    state = drive.state_slice(m)
    rng = np.random.default_rng(0)
    network = controllers.make(run_config.controller, weights,
                               butterfly.butterfly.feather_range_rad)
    for trial in range(20):
        qpos, qvel = flights.initial_qpos(), flights.initial_qvel()
        qpos[3:7] = rng.normal(size=4)
        qpos[3:7] /= np.linalg.norm(qpos[3:7])
        qpos[2] += rng.uniform(-0.2, 0.2)
        qvel[:6] = rng.normal(size=6)
        qpos[butterfly.flap_qpos] += rng.uniform(-0.2, 0.2, 2)  # the wings apart
        step = 12 * (trial + 1)  # a control step
        data.qpos[:], data.qvel[:], data.time = qpos, qvel, step * run_config.flight.dt_s
        row = data.plugin_state[state]
        row[:] = 0
        row[drive.WEIGHTS:] = weights
        row[drive.COM0] = flights.com(flights.initial_qpos())
        row[drive.STARTED] = 1
        row[drive.LAST_CONTROL] = -1
        mujoco.mj_forward(m, data)
        altitude = flights.com(qpos)[2] - flights.com(flights.initial_qpos())[2]
        forward, vertical = flights.com_velocity_xz(qpos[None], qvel[None])
        expected = network(signals.Observation(
            time_s=step * run_config.flight.dt_s, flight=np.array([0]),
            pitch_rad=kinematics.body_pitch(qpos[None, 3:7]), altitude_m=np.array([altitude]),
            flap_rad=qpos[None, butterfly.flap_qpos[0]],
            flap_right_rad=qpos[None, butterfly.flap_qpos[1]],
            flap_state=np.array([float(curve.state(step * run_config.flight.dt_s))]),
            forward_velocity_m_s=forward, vertical_velocity_m_s=vertical,
            pitch_rate_rad_s=-qvel[None, 4], roll_rad=kinematics.body_roll(qpos[None, 3:7]),
            roll_rate_rad_s=qvel[None, 3], yaw_rate_rad_s=qvel[None, 5]))
        # the stroke kept inside the joint, as the Python path keeps it
        stroke = FlapModulation(1, curve, butterfly.butterfly.flap_range_rad, 12,
                                            run_config.flight.dt_s)
        stroke.update(np.array([0]), sides(expected.flap_amplitude, 1),
                      sides(expected.flap_offset_rad, 1))
        row = data.plugin_state[state]
        np.testing.assert_allclose(row[drive.FEATHER],
                                   sides(expected.feathering_rad, 1)[0], atol=1e-12)
        np.testing.assert_allclose(row[drive.AMPLITUDE][1::2], stroke._amplitude[0, :, 1],
                                   atol=1e-12)
        np.testing.assert_allclose(row[drive.OFFSET][1::2], stroke._offset[0, :, 1], atol=1e-12)


def test_a_per_side_network_flies_as_on_the_python_path():
    run_config, weights = _per_side()
    run_config = dataclasses.replace(run_config, flight=dataclasses.replace(
        run_config.flight, duration_s=0.3))
    python, compiled = _python_and_compiled(run_config, weights[None], "cruise")
    assert compiled.terminated == python.terminated
    np.testing.assert_allclose(compiled.final_com_m, python.final_com_m, atol=1e-9)
    # the sides differ: the flight turns and rolls away from a straight line
    assert abs(python.final_com_m[0, 1]) > 1e-4


@pytest.mark.parametrize("amplitude_rate, offset_rate", [(10.0, 7.0), (10.0, np.inf),
                                                        (np.inf, 7.0)])
def test_a_stroke_rate_limit_flies_as_on_the_python_path(amplitude_rate, offset_rate):
    run_config, weights = _per_side()
    run_config = dataclasses.replace(run_config, flight=dataclasses.replace(
        run_config.flight, duration_s=0.3, stroke_amplitude_rate_per_s=amplitude_rate,
        stroke_offset_rate_rad_s=offset_rate))
    python, compiled = _python_and_compiled(run_config, weights[None], "cruise")
    assert compiled.terminated == python.terminated
    np.testing.assert_allclose(compiled.final_com_m, python.final_com_m, atol=1e-9)
    unlimited, _ = _python_and_compiled(dataclasses.replace(run_config, flight=dataclasses.replace(
        run_config.flight, stroke_amplitude_rate_per_s=np.inf, stroke_offset_rate_rad_s=np.inf)),
        weights[None], "cruise")
    assert np.abs(python.final_com_m - unlimited.final_com_m).max() > 1e-3  # it acts


def test_a_stroke_rate_limit_meets_the_joint_as_on_the_python_path(butterfly):
    # amplitudes to 2.5 and offsets to +-40 deg: the joint's range and a_max bind, after
    # the rate limits, on both paths alike
    run_config, weights = _per_side()
    run_config = dataclasses.replace(
        run_config, aero=dataclasses.replace(run_config.aero, added_inertia=False),  # these
        # weights' outputs reach their ends on the swallowtail without its wings' air
        controller=dataclasses.replace(
            run_config.controller, flap_amplitude_range=(0.3, 2.5),
            flap_offset_range_rad=(-np.radians(40.0), np.radians(40.0))),
        flight=dataclasses.replace(run_config.flight, duration_s=0.15,
                                   stroke_amplitude_rate_per_s=20.0,
                                   stroke_offset_rate_rad_s=np.radians(600.0)))
    weights = 20 * weights  # outputs at their ranges' ends
    python, compiled = _python_and_compiled(run_config, weights[None], "cruise")
    np.testing.assert_allclose(compiled.final_com_m, python.final_com_m, atol=1e-9)
    b, curve = factory.build(run_config)
    record = Flights(b, curve, run_config.flight, nthread=1).run(
        1, controllers.make(run_config.controller, weights[None], b.butterfly.feather_range_rad))
    low, high = b.butterfly.flap_range_rad
    a_max = (high - low) / (curve.range_rad[1] - curve.range_rad[0])
    assert np.nanmax(record.flap_amplitude) == pytest.approx(a_max, rel=1e-12)  # a_max binds
    # a stroke of a_max fits the joint with one offset only: the joint sets it, moving the
    # offset by more than its rate limit allows (the joint's range comes first)
    amplitude, offset = record.flap_amplitude[0, 1:], record.flap_offset_rad[0, 1:]
    full = np.isclose(amplitude, a_max, rtol=1e-12, atol=0)
    assert full.any()
    np.testing.assert_allclose(offset[full], (low + high) / 2 - sum(curve.range_rad) / 2,
                               atol=1e-12)
    assert np.abs(np.diff(offset, axis=0)).max() > np.radians(600.0) * 1e-3 * 1.01


def test_a_mirrored_network_flies_as_on_the_python_path_and_keeps_the_flight_symmetric():
    # without the flap input: with it, this random network's lateral feedback grows the
    # two paths' rounding (1e-14 m at 0.02 s) to 5e-5 m by 0.3 s
    run_config, weights = _mirrored(flap=False)
    run_config = dataclasses.replace(run_config, flight=dataclasses.replace(
        run_config.flight, duration_s=0.3))
    python, compiled = _python_and_compiled(run_config, weights[None], "cruise")
    assert compiled.terminated == python.terminated
    np.testing.assert_allclose(compiled.final_com_m, python.final_com_m, atol=1e-9)
    # without lateral inputs the two passes give the wings the same strokes: the
    # butterfly drifts sideways only by the float32 mesh's asymmetry (about 1e-6 m),
    # where the per-side network above turns away by more than 1e-4 m (with roll and
    # yaw inputs, this random network's feedback grows that asymmetry to millimetres)
    controller = dataclasses.replace(run_config.controller,
                                     inputs=("pitch", "altitude", "pitch_rate", "flap_state"))
    run_config = dataclasses.replace(run_config, controller=controller)
    weights = np.random.default_rng(6).normal(0, 0.5, controller.nweight)
    python, compiled = _python_and_compiled(run_config, weights[None], "cruise")
    np.testing.assert_allclose(compiled.final_com_m, python.final_com_m, atol=1e-9)
    assert 1e-9 < abs(python.final_com_m[0, 1]) < 2e-5


def test_mirror_takes_shared_outputs_only(butterfly, curve):
    with pytest.raises(controllers.ControllerError, match="controller.mirror = true takes"
                                                          " outputs for both wings"):
        controllers.ControllerParams(kind="mlp", inputs=("roll",), mirror=True,
                                     outputs=("feathering_left",)).validate()
    mlp = controllers.ControllerParams(kind="mlp", hidden=(3,), inputs=("roll",),
                                       outputs=("feathering_left",))
    cfg = drive.plugin_config(butterfly, curve, FlightParams(), mlp)
    cfg["mirror"] = "true"
    with pytest.raises(drive.DriveError, match="config 'mirror' true takes outputs for both"):
        drive.with_drive(butterfly, cfg)
    cfg["mirror"] = "yes"
    with pytest.raises(drive.DriveError, match="config 'mirror' must be one of false, true"):
        drive.with_drive(butterfly, cfg)


def test_a_flight_that_leaves_the_band_ends_on_the_same_step():
    run_config = config.from_dict({"flight": {"duration_s": 1.0, "altitude_limit_m": 0.02},
                                   "cruise": {"altitude_tolerance_m": 0.01}})
    python, compiled = _python_and_compiled(run_config)
    assert python.terminated == compiled.terminated == ["altitude"]
    assert compiled.steps.tolist() == python.steps.tolist()
    assert 0 < compiled.steps[0] < 12000
    np.testing.assert_array_equal(compiled.final_com_m, python.final_com_m)


def test_a_flight_that_diverges_is_a_numerical_failure_on_the_same_step():
    run_config = config.from_dict({"flight": {"duration_s": 0.5,
                                              "divergence_speed_m_s": 0.5}})
    python, compiled = _python_and_compiled(run_config)
    assert python.terminated == compiled.terminated == ["numerical_failure"]
    assert compiled.steps.tolist() == python.steps.tolist()
    assert compiled.failure == python.failure == ["body speed above 0.5 m/s"]


def test_compiled_generations_score_as_the_python_path():
    run_config = config.from_dict({"flight": {"duration_s": 0.2},
                                   "optimize": {"compiled": True}})
    python_config = dataclasses.replace(
        run_config, optimize=dataclasses.replace(run_config.optimize, compiled=False))
    weights = np.random.default_rng(1).uniform(-1, 1, (4, 25))
    fast = evaluation.evaluate_chunk(config.dumps(run_config), weights, "literal", 1)
    slow = evaluation.evaluate_chunk(config.dumps(python_config), weights, "literal", 1)
    np.testing.assert_allclose(fast.fitness, slow.fitness, rtol=1e-9)
    assert fast.terminated == slow.terminated
    assert fast.steps.tolist() == slow.steps.tolist()


@pytest.mark.parametrize("key, value, message", [
    ("weights", "0 " * 24, "config 'weights' must hold 25 numbers"),
    ("weights", "0 " * 24 + "nan", "config 'weights' must hold finite decimal numbers"),
    ("weights", "0 " * 26, "config 'weights' must hold 25 numbers for this network, got 26"),
    ("frequency", "0x10", r"config 'frequency' must hold 1 finite decimal number\(s\), got '0x10'"),
    ("servo", "0x1p10 0.7", "config 'servo' must hold 2 finite decimal"),
    ("frequency", "inf", "config 'frequency' must hold 1 finite decimal"),
    ("targets", "0 " * 800, "config 'targets' must hold 1 to 256 points .* got 800 numbers"),
    ("keyframes", "0 0 1e-300 1 0.5 0", "phases must lie at least 1e-06 of a wingbeat apart"),
    ("keyframes", "0 0 0.5 1 0.9999999 0", r"the last from the first one's next too \(got 1e-07\)"),
    ("flap", "flap_left flap_left", "they name 'flap_left' twice"),
    ("flap", "feather_left feather_right", "'feather_left' twice"),
    ("flap", "flap_right flap_left", "the left actuators .* must drive the flapping joint and"
                                     " then the feathering joint of one wing"),
    ("feather", "feather_right feather_left", "the left actuators"),
    ("keyframes", "0 0 0.5 1", "config 'keyframes' must hold 3 to 1000"),
    ("keyframes", "0 0 " * 1001, "config 'keyframes' must hold 3 to 1000"),
    ("keyframes", "0 0 0.6 1 0.5 0", "phases must increase strictly"),
    ("network", "rnn", "config 'network' must be one of none, paper, mlp"),
    ("control_period", "1.05e-4", "config 'control_period'"),
    ("fitness", "speed", "config 'fitness' must be one of"),
    ("command_shape", "ramp", "config 'command_shape' must be one of hold, linear"),
    ("flap", "flap_left wing", "'wing' is not an actuator on a hinge joint"),
    ("stroke_rate", "10", "config 'stroke_rate' must hold 2 number"),
    ("stroke_rate", "10 0", "config 'stroke_rate' .* must be > 0"),
])
def test_a_malformed_config_fails_to_load_naming_the_key(butterfly, curve, key, value,
                                                         message):
    cfg = drive.plugin_config(butterfly, curve, FlightParams(),
                              controllers.ControllerParams(), np.zeros(25))
    cfg[key] = value
    with pytest.raises(drive.DriveError, match=message) as refused:
        drive.with_drive(butterfly, cfg)
    assert str(refused.value).count("papilio.drive:") == 1  # the reason, once


def test_a_crossed_pair_of_wings_is_refused(butterfly, curve):
    """The left wing is the one on +y: both pairs named right first cross the wings."""
    cfg = drive.plugin_config(butterfly, curve, FlightParams())
    cfg["flap"], cfg["feather"] = "flap_right flap_left", "feather_right feather_left"
    with pytest.raises(drive.DriveError, match="name the left wing first: its body"
                                               " \\('wing_right'\\) must lie on the \\+y side"):
        drive.with_drive(butterfly, cfg)


def test_a_shared_output_beside_its_side_fails_to_load(butterfly, curve):
    mlp = controllers.ControllerParams(kind="mlp", hidden=(3,), inputs=("roll",),
                                       outputs=("feathering_left", "flap_offset"))
    cfg = drive.plugin_config(butterfly, curve, FlightParams(), mlp)
    cfg["outputs"] = "feathering_left feathering"
    with pytest.raises(drive.DriveError, match="names 'feathering' for both wings and"
                                               " 'feathering_left' for one"):
        drive.with_drive(butterfly, cfg)


def test_rk4_is_refused(curve):
    butterfly = model.build()
    spec = butterfly.spec.copy()
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    rk4 = dataclasses.replace(butterfly, spec=spec, model=spec.compile())
    with pytest.raises(drive.DriveError, match="one-stage integrator"):
        drive.with_drive(rk4, drive.plugin_config(rk4, curve, FlightParams()))


def test_weights_that_do_not_fit_the_mjcf_network_fail_to_load(tmp_path):
    xml = tmp_path / "butterfly.xml"
    subprocess.run([sys.executable, "-m", "papilio.cli", "model", "--weights", "cruise",
                    "--out", str(xml)], check=True, capture_output=True)
    text = xml.read_text()
    start = text.index('key="weights" value="') + len('key="weights" value="')
    cut = text[:start] + text[start:].split(" ", 1)[1]  # one number fewer
    texture = {path.name: path.read_bytes() for path in tmp_path.glob("*.png")}  # beside it
    with pytest.raises(ValueError, match="config 'weights' must hold 163 numbers"):
        mujoco.MjModel.from_xml_string(cut, texture)


FRESH = """
import sys, mujoco, numpy as np
from mujoco import rollout
m = mujoco.MjModel.from_xml_path(sys.argv[1])
d = mujoco.MjData(m)
mujoco.mj_resetDataKeyframe(m, d, m.key("start").id)
spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
state = np.empty(mujoco.mj_stateSize(m, spec))
mujoco.mj_getState(m, d, state, spec)
states, _ = rollout.rollout(m, d, state[None], nstep=round(10.0 / m.opt.timestep))
mujoco.mj_setState(m, d, states[0, -1], spec)
i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_PLUGIN, "drive")
print(list(d.plugin_state[m.plugin_stateadr[i]:m.plugin_stateadr[i] + 11]))
print(sorted(k for k in sys.modules if k.startswith("papilio")))
"""


def test_a_fresh_mujoco_process_flies_the_written_model_through_rollout(tmp_path):
    xml = tmp_path / "butterfly.xml"
    subprocess.run([sys.executable, "-m", "papilio.cli", "model", "--preset", "swallowtail",
                    "--weights", "cruise", "--out", str(xml)], check=True,
                   capture_output=True)
    out = subprocess.run([sys.executable, "-c", FRESH, str(xml)], check=True,
                         capture_output=True, text=True, env={**os.environ}).stdout
    state_line, modules_line = out.strip().splitlines()
    state = eval(state_line)
    assert modules_line == "['papilio', 'papilio._native']"  # the plugin's loader only
    assert state[drive.STATUS] == 0 and state[drive.STEPS] == 120000  # 10 s flown
    final = state[drive.FINAL_COM]
    assert abs(final[2]) < 0.05  # level, as the network flies in papilio
    assert 1.0 < final[0] / 10.0 < 3.0
    assert state[drive.SCORE] > 9.9  # seconds within the cruise tolerance


def test_the_external_mode_takes_the_hosts_commands_and_nothing_of_a_network(butterfly, curve):
    mlp = controllers.ControllerParams(kind="mlp")
    plain = drive.plugin_config(butterfly, curve, FlightParams())
    with pytest.raises(drive.DriveError, match="replaces the network"):
        drive.external(drive.plugin_config(butterfly, curve, FlightParams(), mlp),
                       mlp)
    cfg = drive.external(plain, mlp)
    m = drive.with_drive(butterfly, cfg).model
    data = mujoco.MjData(m)
    state = data.plugin_state[drive.state_slice(m)]
    assert state[drive.WEIGHTS:].tolist() == [0] * 6  # nominal until written
    low, high = m.joint(model.FEATHER_JOINTS[0]).range
    # actions: feathering a quarter of the way down, half way up; nominal stroke
    state[drive.WEIGHTS:] = [-0.25, 0.5, 0.0, 0.0, 0.0, 0.0]
    for _ in range(40):
        mujoco.mj_step(m, data)
    np.testing.assert_allclose(data.ctrl[list(butterfly.feather_ctrl)],
                               [0.25 * low, 0.5 * high], rtol=1e-15)
    state[drive.WEIGHTS:] = [-7.0, 3.0, 0.0, 0.0, 0.0, 0.0]  # clipped to [-1, 1]
    for _ in range(40):
        mujoco.mj_step(m, data)
    np.testing.assert_allclose(data.ctrl[list(butterfly.feather_ctrl)], [low, high],
                               rtol=1e-15)
    with pytest.raises(drive.DriveError, match="config 'weights' does not apply to network"
                                               " external"):
        drive.with_drive(butterfly, {**cfg, "weights": "0"})
