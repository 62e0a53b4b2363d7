"""The envs read their observation and reward from papilio.drive's state (its
OBSERVED and REWARD slots, csrc/drive/reward.c): here they are held to their Python
twins, papilio.flight.observation.observe and papilio.tasks.task's rewards, computed
from the simulations' qpos and qvel alone."""

import numpy as np
import pytest

from papilio import env
from papilio.compiled import drive
from papilio.control import signals
from papilio.flight import course, observation
from papilio.tasks import task as task_

COURSE = [[0.3, 0.0, 0.0], [0.6, 0.1, 0.0], [0.8, 0.3, 0.0]]


def python_twin(vector: env.ButterflyVectorEnv) -> tuple[np.ndarray, task_.Snapshot]:
    """(the task's inputs over their scales (n, k), the task's Snapshot) of the vector
    env's butterflies now, from qpos, qvel, the time and the course alone."""
    qpos, qvel = np.array(vector._qpos), np.array(vector._qvel)
    state = vector._plugin[:, vector._state]
    com0 = state[:, drive.COM0]
    com = vector.flights.com(qpos) - com0
    velocity_xz = vector.flights.com_velocity_xz(qpos, qvel)
    dt = vector.run_config.flight.dt_s
    time = np.round(np.array(vector._time) / dt) * dt  # the step's time, as the drive's
    course_, target = {}, None
    if vector.ntarget:
        points = vector._points()
        if vector.moving:
            target = course.target_at(points, vector.interval_s, time[:, None])[:, 0]
        else:
            passed = state[:, drive.NEXT_TARGET].astype(int)
            target = points[np.arange(len(points)), np.minimum(passed, vector.ntarget - 1)]
            reached = vector._plugin[:, vector._reached_columns()]
            course_ = {"passed": passed, "distance_m": np.linalg.norm(com - target, axis=1),
                       "legs_m": course.legs(points), "last_reached_s": reached[:, -1]}
    seen = observation.observe(
        vector.butterfly, qpos, time_s=np.nan, flights=np.arange(len(qpos)),
        altitude_m=com[:, 2], flap_state=vector.curve.state(time), qvel=qvel,
        velocity_xz=velocity_xz, com_m=com, target_m=target)
    snapshot = task_.Snapshot(velocity_xz[0], state[:, drive.SCORE].copy(), **course_)
    return signals.input_signal(seen, vector.inputs), snapshot


@pytest.mark.parametrize("task", ["cruise", "waypoints", "follow"])
def test_the_drives_observation_and_reward_are_their_python_twins(task):
    targets = COURSE if task == "waypoints" else None
    vector = env.ButterflyVectorEnv(3, task, duration_s=0.3, targets_m=targets, nthread=1)
    observed, _ = vector.reset(seed=5)
    inputs, before = python_twin(vector)
    np.testing.assert_allclose(observed, inputs.astype(np.float32), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(vector._plugin[:, vector._columns["inputs"]]
                               * vector._inverse_scale, inputs, rtol=1e-12, atol=1e-14)
    score = vector.task.make_fitness(vector.run_config.flight, vector.run_config.cruise,
                                     vector.run_config.butterfly.total_mass_kg,
                                     vector.run_config.task.course
                                     if vector.run_config.task.flies_course else None)
    progress = vector.task.progress(before)
    actions = np.random.default_rng(2).uniform(-1, 1, (300, 3, 6))
    compared = 0
    for action in actions:
        restarting = vector._done.copy()
        _, reward, terminated, truncated, info = vector.step(action)
        inputs, now = python_twin(vector)
        after = vector.task.progress(now)
        terms = vector.task.reward_terms(score, progress, after, now)
        flown = ~restarting  # a restarted butterfly earns nothing this step
        np.testing.assert_allclose(
            vector._plugin[flown][:, vector._columns["inputs"]] * vector._inverse_scale,
            inputs[flown], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(reward[flown], vector.task.combine(terms)[flown],
                                   rtol=1e-10, atol=1e-15)
        for name in vector.task.reward_names:
            np.testing.assert_allclose(info[f"reward_{name}"][flown], terms[name][flown],
                                       rtol=1e-10, atol=1e-15)
        progress = after
        compared += int(flown.sum())
    assert compared > 600
    assert set(vector.task.reward_names) == set(terms)
