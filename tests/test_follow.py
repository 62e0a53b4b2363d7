"""The follow task: a moving target's path, its fitness and termination, the compiled
path against the Python path, the env, the mocap target of a written model, the glTF
export's target node, and bad input."""

import dataclasses
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from pygltflib import GLTF2

from papilio import cli, env
from papilio.compiled import drive
from papilio.config import factory
from papilio.config import schema as config
from papilio.control import controllers
from papilio.flight import course
from papilio.flight.params import ALTITUDE, COMPLETE, NUMERICAL, TIME
from papilio.flight.record import DISCARD
from papilio.runs import replay
from papilio.tasks import fitness, registry as tasks
from test_visuals import _viewer_report, validate


def _follow(duration_s=1.0, **task):
    return config.from_dict({"preset": "swallowtail", "flight": {"duration_s": duration_s},
                             "task": {"name": "follow", **task}})


def test_a_moving_target_goes_linearly_between_its_points_and_holds_the_last():
    points = np.array([[[0.0, 0, 0], [1.0, 0, 0], [1.0, 2.0, 0]]])
    at = course.target_at(points, 0.5, np.array([[0.0, 0.25, 0.5, 0.875, 1.0, 7.0]]))
    np.testing.assert_array_equal(at[0], [[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [1, 1.5, 0],
                                          [1, 2, 0], [1, 2, 0]])
    moving = course.Course(tuple(map(tuple, points[0])), 0.1, interval_s=0.5)
    progress = course.Progress(1, moving)
    # passing through every point passes none: a moving target has no point to pass
    assert progress.walk(np.arange(1), points, 0, 0.5).tolist() == [4]
    assert progress.next.tolist() == [0] and np.isnan(progress.reached_s).all()
    np.testing.assert_array_equal(progress.target(np.arange(1), 0.75), [[1.0, 1.0, 0]])


@pytest.mark.parametrize("kind", course.PATH_KINDS)
def test_a_path_starts_ahead_and_moves_at_its_speed_within_its_sway(kind):
    shape = course.PathShape(kind=kind)
    paths = course.draw_paths(7, 20, shape)
    assert paths.shape == (20, course.MAX_TARGETS, 3)
    np.testing.assert_array_equal(paths, course.draw_paths(7, 20, shape))  # seeded
    assert not np.array_equal(paths[0], paths[1])
    np.testing.assert_allclose(paths[:, 0], [[shape.lead_m, 0, 0]] * 20, atol=1e-15)
    speed = np.linalg.norm(np.diff(paths, axis=1), axis=-1) / shape.interval_s
    ahead = np.diff(paths[..., 0], axis=1) / shape.interval_s
    peak = math.hypot(shape.speed_m_s, 2 * math.pi * shape.amplitude_m / shape.period_s)
    assert speed.max() <= peak * (1 + 1e-9) and ahead.min() > 0.8 * shape.speed_m_s
    if kind == "sway":  # the stem stays within twice the sway of the straight line
        np.testing.assert_allclose(ahead, shape.speed_m_s)
        assert np.abs(paths[..., 1]).max() <= 2 * shape.amplitude_m + 1e-12
        assert np.abs(paths[..., 1]).max() > shape.amplitude_m
    else:
        np.testing.assert_allclose(speed, shape.speed_m_s)
    assert not paths[..., 2].any()


def test_the_follow_fitness_counts_closeness_over_the_flight_time():
    moving = course.Course(((0.0, 0.0, 0.0),) * 2, 0.1, interval_s=1.0)
    score = fitness.Follow(moving, duration_s=2.0, dt_s=1e-3)
    target = np.zeros((1, 3, 3))
    track = np.array([[[0.0, 0.0, 0.0], [0.06, 0.0, 0.08], [0.0, -0.3, 0.0]]])
    np.testing.assert_allclose(score.track_terms(track, target), [[1e-3, 0.5e-3, 0.1e-3]])
    assert fitness.make("follow", config.from_dict({}).flight, fitness.CruiseParams(), 1e-3,
                        moving).course is moving
    with pytest.raises(fitness.FitnessError, match="needs a moving target"):
        fitness.make("follow", config.from_dict({}).flight, fitness.CruiseParams(), 1e-3,
                     course.Course(((1.0, 0, 0),)))


def test_the_follow_task_ends_on_the_band_and_failures_not_on_losing_the_target():
    task = tasks.TASKS["follow"]
    assert task.terminates(ALTITUDE) and task.terminates(NUMERICAL)
    assert not task.terminates(COMPLETE) and not task.terminates(TIME)
    assert task.success == TIME
    # a flight that flies through its (motionless) target and far away from it flies on
    rc = _follow(0.3, follow_speed_m_s=1e-9, follow_amplitude_m=0.0, follow_lead_m=0.05)
    butterfly, curve = factory.build(rc)
    flights = factory.flights_of(rc, butterfly, curve)
    python = flights.run(1, score=factory.fitness_of(rc))
    compiled = drive.CompiledFlights(flights, fitness_name="follow", nthread=1).run(n=1)
    assert python.terminated == compiled.terminated == [TIME]
    distance = np.linalg.norm(python.com_m[0] - [0.05, 0, 0], axis=1)
    assert distance.min() < 0.02 and distance[-1] > 0.2  # through it, and 0.2 m past it


def test_the_compiled_path_follows_a_moving_target_as_the_python_path():
    """Random networks seeing the target, some leaving a narrow band: the same ends on
    the same steps, and the same closeness summed, to rounding."""
    rc = _follow()
    rc = dataclasses.replace(rc, flight=dataclasses.replace(rc.flight, altitude_limit_m=0.1))
    butterfly, curve = factory.build(rc)
    flights = factory.flights_of(rc, butterfly, curve)
    assert flights.course.moving
    weights = np.random.default_rng(3).normal(0, 0.3, (4, rc.controller.nweight))
    network = controllers.make(rc.controller, weights, butterfly.butterfly.feather_range_rad)
    score = factory.fitness_of(rc)
    python = flights.run(4, network, score=score, sink=DISCARD)
    compiled = drive.CompiledFlights(flights, rc.controller, "follow", nthread=1).run(weights)
    assert compiled.terminated == python.terminated
    assert ALTITUDE in python.terminated
    assert compiled.steps.tolist() == python.steps.tolist()
    np.testing.assert_allclose(compiled.score, python.score, rtol=0, atol=1e-12)
    h = score.flight_fitness(python)
    np.testing.assert_allclose(score.flight_fitness(compiled), h, rtol=0, atol=1e-12)
    assert (h > 0).all() and len(set(h.round(6))) == 4
    # each on its own path (training_courses): a path of its own changes its score
    paths = course.draw_paths(5, 4, rc.task.path_shape)
    python = flights.run(4, network, score=score, sink=DISCARD, course_points=paths)
    own = drive.CompiledFlights(flights, rc.controller, "follow", nthread=1).run(
        weights, course_points=paths)
    np.testing.assert_allclose(own.score, python.score, rtol=0, atol=1e-12)
    assert not np.allclose(own.score, compiled.score)


def test_the_controller_sees_the_target_where_it_is_at_each_control_period():
    seen = []

    class Spy:
        closed_loop = True
        observes_velocity = False

        def __call__(self, observation):
            seen.append(observation)
            return np.zeros(len(observation.flight))

    rc = _follow(0.2, follow_amplitude_m=0.3, follow_period_s=0.4)
    butterfly, curve = factory.build(rc)
    record = factory.flights_of(rc, butterfly, curve).run(1, Spy())
    target = course.target_at(np.array(rc.task.course.points)[None], rc.task.follow_interval_s,
                              record.time_s[None])[0]
    distance = np.linalg.norm(target - record.com_m[0], axis=1)  # a sample each period
    observed = np.array([o.target_distance_m[0] for o in seen])
    np.testing.assert_allclose(observed, distance[:len(observed)], rtol=0, atol=1e-12)
    assert observed.max() - observed.min() > 0.1  # it moved
    left = np.array([o.target_left[0] for o in seen])
    assert left.max() > 0.5 and left.min() < -0.2  # and swayed from side to side


def test_follow_rewards_sum_to_the_fitness_h_of_the_python_paths_flight():
    vector = env.ButterflyVectorEnv(1, "follow", duration_s=0.3, nthread=1, start_spread_m_s=0)
    path = vector.run_config.task.course.points
    vector.reset(seed=0, options={"targets_m": path})
    rewards, ended = [], False
    while not ended:
        _, reward, terminated, truncated, info = vector.step(np.zeros((1, 6)))
        rewards.append(reward[0])
        ended = terminated[0] or truncated[0]
    assert info["reason"][0] == TIME and "points_passed" not in info
    rc = vector.run_config
    butterfly, curve = factory.build(rc)
    score = factory.fitness_of(rc)
    python = factory.flights_of(rc, butterfly, curve).run(1, score=score, sink=DISCARD)
    h = score.flight_fitness(python)[0]
    assert len(rewards) == 300 and 0.05 < h < 1
    np.testing.assert_allclose(sum(rewards), h, rtol=1e-9)
    # a random path each episode otherwise, the config's kind, from the env's generator
    vector.reset(seed=1)
    first = vector._points()[0].copy()
    vector.reset(seed=2)
    assert not np.array_equal(first, vector._points()[0])
    np.testing.assert_array_equal(first, course.draw_path(np.random.default_rng(1),
                                                          vector.run_config.task.path_shape))


@pytest.mark.parametrize("argv, message", [
    (["--set", "task.follow_path=zigzag"], "task.follow_path"),
    (["--set", "task.follow_speed_m_s=5"], "task.follow_speed_m_s"),
    (["--duration", "6"], "task.follow_interval_s: the follow task's path runs 255 x 0.02 s"),
    (["--set", "task.targets_m=[[1,0,0]]"], "task.targets_m belongs to the waypoints task"),
])
def test_bad_follow_options_are_refused(tmp_path, capsys, argv, message):
    out = tmp_path / "run"
    assert cli.main(["optimize", "--task", "follow", *argv, "--out", str(out), "--quiet"]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_the_drive_refuses_a_target_body_that_is_not_a_mocap_body_or_beside_a_path():
    rc = _follow(0.1)
    butterfly, curve = factory.build(rc)
    moving = rc.task.course
    cfg = drive.plugin_config(butterfly, curve, rc.flight, fitness_name="follow",
                              course_=moving, target_body="body")
    with pytest.raises(drive.DriveError, match="config 'target_body': 'body' is not a mocap"
                                               " body"):
        drive.with_drive(butterfly, cfg)
    cfg = drive.plugin_config(butterfly, curve, rc.flight, fitness_name="follow",
                              course_=moving)
    with pytest.raises(drive.DriveError, match="give it without 'targets'"):
        drive.with_drive(butterfly, {**cfg, "target_body": drive.TARGET_BODY},
                         target_m=np.zeros(3))
    with pytest.raises(drive.DriveError, match="fitness 'follow' needs a moving target"):
        drive.with_drive(butterfly, {**cfg, "target_interval": "0"})
    with pytest.raises(drive.DriveError, match="fitness 'waypoints' needs a course of points"):
        drive.with_drive(butterfly, {**cfg, "fitness": "waypoints"})
    with pytest.raises(drive.DriveError, match="config 'target_interval' must be >= 0"):
        drive.with_drive(butterfly, {**cfg, "target_interval": "-1"})


FRESH = """
import sys, mujoco, numpy as np
m = mujoco.MjModel.from_xml_path(sys.argv[1])
side = float(sys.argv[2])  # the target's sideways speed, m/s (+: to the left)
d = mujoco.MjData(m)
mujoco.mj_resetDataKeyframe(m, d, m.key("start").id)
target, body = m.body("target").mocapid[0], m.body("body").id
start = d.mocap_pos[target].copy()
for _ in range(round(1.0 / m.opt.timestep)):
    d.mocap_pos[target] = start + [1.5 * d.time, side * d.time, 0.0]
    mujoco.mj_step(m, d)
w, x, y, z = d.xquat[body]
i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_PLUGIN, "drive")
state = d.plugin_state[m.plugin_stateadr[i]:]
print([float(v) for v in (*d.xpos[body], np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)),
                          state[0])])
print(sorted(k for k in sys.modules if k.startswith("papilio")))
"""


def test_a_fresh_mujoco_process_flies_after_the_models_mocap_target(tmp_path):
    """papilio model --weights follow: the target is a mocap body that the drive reads;
    a host moving it to the left or right turns the butterfly that way."""
    xml = tmp_path / "follow.xml"
    subprocess.run([sys.executable, "-m", "papilio.cli", "model", "--weights", "follow",
                    "--out", str(xml)], check=True, capture_output=True)
    flown = {}
    for side in (0.0, 0.5, -0.5):
        out = subprocess.run([sys.executable, "-c", FRESH, str(xml), str(side)], check=True,
                             capture_output=True, text=True, env={**os.environ}).stdout
        state_line, modules_line = out.strip().splitlines()
        assert modules_line == "['papilio', 'papilio._native']"  # the plugin's loader only
        flown[side] = eval(state_line)
    assert [flown[side][4] for side in flown] == [0, 0, 0]  # all still flying after 1 s
    ahead, left, right = flown[0.0], flown[0.5], flown[-0.5]
    assert left[1] > ahead[1] + 0.15 and right[1] < ahead[1] - 0.15  # y: it followed
    assert left[3] > ahead[3] + 0.2 and right[3] < ahead[3] - 0.2  # and turned, rad


@pytest.fixture(scope="module")
def follow_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("follow") / "run"
    assert cli.main(["fly", "--weights", "follow", "--fast", "--duration", "0.4", "--out",
                     str(out), "--quiet"]) == 0
    return out


def test_the_glb_of_a_follow_flight_animates_its_target_and_passes_the_validator(follow_run,
                                                                               tmp_path):
    out = tmp_path / "follow.glb"
    assert cli.main(["export", str(follow_run), "--out", str(out)]) == 0
    report = validate(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    document = GLTF2().load(str(out))
    names = [n.name for n in document.nodes]
    assert names == ["body", "wing_left", "wing_right", "target"]
    channel, = [c for c in document.animations[0].channels if c.target.node == 3]
    assert channel.target.path == "translation"
    sampler = document.animations[0].samplers[channel.sampler]
    times = _floats(document, sampler.input)
    samples = _floats(document, sampler.output).reshape(-1, 3)
    flight = replay.load(follow_run)
    expected = flight.target_track(times)
    # y-up: glTF (x, y, z) is MuJoCo's (x, z, -y)
    np.testing.assert_allclose(samples, expected[:, [0, 2, 1]] * [1, 1, -1], atol=1e-6)
    assert samples[-1, 0] - samples[0, 0] == pytest.approx(1.5 * times[-1], rel=1e-3)


def test_the_viewer_draws_a_follow_flights_moving_target(follow_run, tmp_path):
    """papilio view: a sphere of the target's radius on flight.glb's animated node
    target, in headless Chromium."""
    from papilio.outputs import viewer
    runs = json.loads(viewer.site([follow_run])["/api/runs"])
    assert runs[0]["moving_target"] == "target" and "targets" not in runs[0]
    assert runs[0]["target_radius_m"] == replay.load(follow_run).target_radius_m
    report = _viewer_report([follow_run], tmp_path / "shot.png")
    assert report["errors"] == [] and report["viewerErrors"] == []
    assert report["movingTargets"] == 1 and report["targets"] == 0


def test_the_glb_of_a_course_holds_its_points(tmp_path):
    run, targets = tmp_path / "run", tmp_path / "course.csv"
    targets.write_text("0.3,0,0\n0.6,0.1,0\n")
    assert cli.main(["fly", "--task", "waypoints", "--targets", str(targets), "--duration",
                     "0.1", "--out", str(run), "--quiet"]) == 0
    out = tmp_path / "course.glb"
    assert cli.main(["export", str(run), "--out", str(out)]) == 0
    report = validate(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    document = GLTF2().load(str(out))
    points = {n.name: n.translation for n in document.nodes if n.name.startswith("course")}
    assert sorted(points) == ["course_point_0", "course_point_1"]
    com = replay.load(run).com_track(np.zeros(1))[0]
    np.testing.assert_allclose(points["course_point_1"], [com[0] + 0.6, com[2], -com[1] - 0.1],
                               atol=1e-9)


def _floats(document, accessor_index):
    accessor = document.accessors[accessor_index]
    view = document.bufferViews[accessor.bufferView]
    blob = document.binary_blob()
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[accessor.type]
    return np.frombuffer(blob, np.float32, accessor.count * width,
                         view.byteOffset + (accessor.byteOffset or 0)).astype(float)
