"""papilio.env against gymnasium's conventions: spaces, registration, make_vec,
reset options, seeds, info, bad actions, numerical failures, copies and close."""

import copy
import gc
import os
import pickle
import subprocess
import sys
import weakref

import gymnasium
import numpy as np
import pytest

from papilio import env
from papilio.tasks import registry as tasks
from papilio.flight.params import ALTITUDE, COMPLETE, NUMERICAL, TIME

COURSE = [[0.3, 0.0, 0.0], [0.6, 0.1, 0.0], [0.8, 0.3, 0.0], [0.9, 0.6, 0.05]]
"""A course of as many points as Waypoints-v0's (env.COURSE_POINTS)."""
IDS = {task: env_id for env_id, task in env.ENVS.items()}


def test_spaces_are_float32_with_the_known_bounds_and_the_env_has_its_dt():
    made = gymnasium.make("papilio/Waypoints-v0", duration_s=0.01)
    space = made.observation_space
    assert space.dtype == np.float32 and made.action_space.dtype == np.float32
    bounds = dict(zip(tasks.TASKS["waypoints"].inputs, zip(space.low, space.high)))
    assert bounds["pitch"] == (-1.0, 1.0) and bounds["roll"] == (-2.0, 2.0)
    assert bounds["flap_state"] == (-1.0, 1.0) and bounds["target_up"] == (-1.0, 1.0)
    assert bounds["target_distance"] == (0.0, np.inf)
    assert bounds["altitude"] == (-np.inf, np.inf)  # it leaves its band on the last step
    observation, _ = made.reset(seed=0)
    assert observation.dtype == np.float32 and space.contains(observation)
    unwrapped = made.unwrapped
    assert unwrapped.dt == pytest.approx(1e-3) and unwrapped.metadata["render_fps"] == 1000
    assert made.spec.max_episode_steps == 5000  # 5 s of 1 ms steps
    vector = env.ButterflyVectorEnv(3, "cruise", duration_s=0.01)
    assert vector.observation_space.shape == (3, 7) and vector.observation_space.dtype == np.float32
    assert vector.action_space.shape == (3, 6) and vector.dt == unwrapped.dt


def test_make_vec_forwards_its_keywords_to_the_vector_env():
    vector = gymnasium.make_vec("papilio/Cruise-v0", num_envs=2,
                                vectorization_mode="vector_entry_point", render_mode="rgb_array",
                                max_episode_steps=3, duration_s=0.05, width=64, height=48)
    assert isinstance(vector, env.ButterflyVectorEnv) and vector.num_envs == 2
    vector.reset(seed=0)
    for _ in range(3):
        _, _, terminated, truncated, info = vector.step(np.zeros((2, 6), dtype=np.float32))
    assert truncated.all() and not terminated.any()
    assert list(info["reason"]) == [env.STEP_LIMIT] * 2
    frames = vector.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3)
    vector.close()
    default = gymnasium.make_vec("papilio/Waypoints-v0", num_envs=2, duration_s=0.05)
    assert isinstance(default, env.ButterflyVectorEnv) and default.max_episode_steps == 5000


def test_the_same_step_autoreset_gives_the_next_step_modes_episodes_one_step_sooner():
    """SAME_STEP resets an ended butterfly in the step that ended it: its final
    observation and info as gymnasium's SyncVectorEnv gives them, and the next
    episode's first observation, which NEXT_STEP gives on the step after."""
    arguments = dict(num_envs=2, duration_s=0.004, vectorization_mode="vector_entry_point")
    same = gymnasium.make_vec("papilio/Cruise-v0", autoreset_mode=gymnasium.vector.AutoresetMode
                              .SAME_STEP, **arguments)
    assert same.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    following = gymnasium.make_vec("papilio/Cruise-v0", **arguments)
    assert following.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    same.reset(seed=3)
    following.reset(seed=3)
    actions = np.random.default_rng(0).uniform(-1, 1, (4, 2, 6))
    for action in actions:
        got, want = same.step(action), following.step(action)
    np.testing.assert_array_equal(got[1], want[1])
    assert got[3].all() and want[3].all() and "final_obs" not in want[4]
    info = got[4]
    assert info["_final_obs"].all() and info["_final_info"].all()
    np.testing.assert_array_equal(np.stack(info["final_obs"]), want[0])
    assert list(info["final_info"]["reason"]) == [TIME, TIME] == list(want[4]["reason"])
    assert list(info["reason"]) == ["", ""] and not info["reward_level"].any()
    reset_observation, *_ = following.step(actions[0])  # NEXT_STEP's reset step
    np.testing.assert_array_equal(got[0], reset_observation)
    np.testing.assert_array_equal(same.step(actions[1])[0], following.step(actions[1])[0])
    with pytest.raises(env.EnvError, match="autoreset_mode must be NextStep or SameStep"):
        env.ButterflyVectorEnv(1, "cruise", autoreset_mode="Disabled")


def test_gymnasiums_sync_vector_env_steps_single_envs_through_their_ends():
    """SyncVectorEnv resets an ended single env itself, so it never steps one."""
    vector = gymnasium.make_vec("papilio/Cruise-v0", num_envs=2, vectorization_mode="sync",
                                duration_s=0.003)
    vector.reset(seed=0)
    for _ in range(7):
        observation, _, _, truncated, info = vector.step(np.zeros((2, 6), dtype=np.float32))
    assert observation.dtype == np.float32 and truncated.all()
    assert list(info["reason"]) == [TIME, TIME]
    vector.close()


def test_reset_options_set_the_course_and_the_start_for_that_episode_alone():
    vector = env.ButterflyVectorEnv(2, "waypoints", duration_s=0.05, nthread=1)
    vector.reset(seed=0, options={"targets_m": COURSE, "velocity_m_s": [1.2, 0.0, 0.1]})
    np.testing.assert_array_equal(vector._points(), [COURSE, COURSE])
    np.testing.assert_array_equal(vector._qvel[:, 0:3], [[1.2, 0.0, 0.1]] * 2)
    rows = np.array([COURSE, np.array(COURSE) * 2])
    vector.reset(seed=0, options={"targets_m": rows, "velocity_m_s": [[1.0, 0, 0], [2.0, 0, 0]]})
    np.testing.assert_array_equal(vector._points(), rows)
    assert list(vector._qvel[:, 0]) == [1.0, 2.0]
    vector.reset(seed=0)  # drawn again
    assert not np.allclose(vector._points()[0], COURSE)
    qpos = vector.flights.initial_qpos() + np.r_[[0.5, 0.0, 0.0], np.zeros(vector.model.nq - 3)]
    qvel = vector.flights.initial_qvel()
    observation, _ = vector.reset(options={"qpos": qpos, "qvel": qvel})
    np.testing.assert_array_equal(vector._qpos, [qpos, qpos])
    np.testing.assert_array_equal(vector._qvel, [qvel, qvel])
    altitude = tasks.TASKS["waypoints"].inputs.index("altitude")
    assert observation[:, altitude].tolist() == [0.0, 0.0]  # measured from that start
    single = gymnasium.make("papilio/Cruise-v0", duration_s=0.05)
    _, info = single.reset(options={"velocity_m_s": [1.0, 0.0, 0.0]})
    assert single.unwrapped.vector._qvel[0, 0] == 1.0 and info["reason"] == ""


def test_reset_options_are_refused_by_name():
    vector = env.ButterflyVectorEnv(2, "waypoints", duration_s=0.05, nthread=1)
    with pytest.raises(env.EnvError, match=r"unknown reset option\(s\) 'course', 'speed';"
                                           r" the env takes: targets_m, velocity_m_s, qpos"):
        vector.reset(options={"course": COURSE, "speed": 1.0})
    with pytest.raises(env.EnvError, match=r"targets_m must have shape \(4, 3\) or \(2, 4, 3\)"
                                           r" \(m\), got shape \(2, 3\)"):
        vector.reset(options={"targets_m": COURSE[:2]})
    with pytest.raises(env.EnvError, match="velocity_m_s must hold finite numbers"):
        vector.reset(options={"velocity_m_s": [np.nan, 0, 0]})
    with pytest.raises(env.EnvError, match="as velocity_m_s or within qvel, not both"):
        vector.reset(options={"velocity_m_s": [1, 0, 0], "qvel": vector.flights.initial_qvel()})
    with pytest.raises(env.EnvError, match="targets_m is a course: the cruise task flies none"):
        gymnasium.make("papilio/Cruise-v0").reset(options={"targets_m": COURSE})


@pytest.mark.parametrize("task", ["cruise", "waypoints"])
def test_every_task_starts_at_random_from_the_seed(task):
    made = gymnasium.make(IDS[task], duration_s=0.05)
    first, _ = made.reset(seed=1)
    velocity = made.unwrapped.vector._qvel[0, 0:3].copy()
    again, _ = made.reset(seed=1)
    np.testing.assert_array_equal(first, again)
    other, _ = made.reset(seed=2)
    assert not np.array_equal(first, other)
    initial = np.array(made.unwrapped.vector.run_config.flight.initial_velocity_m_s)
    spread = made.unwrapped.vector.start_spread_m_s
    assert spread == 0.1 and velocity[1] == initial[1]
    assert 0 < np.abs(velocity - initial).max() <= spread
    fixed = gymnasium.make(IDS[task], duration_s=0.05, start_spread_m_s=0)
    fixed.reset(seed=1)
    np.testing.assert_array_equal(fixed.unwrapped.vector._qvel[0, 0:3], initial)


def _run(made, action, seed=0, options=None, limit=10_000):
    """Step made (a single env) with action from a reset to its episode's end:
    (rewards, the last info)."""
    made.reset(seed=seed, options=options)
    rewards = []
    for _ in range(limit):
        _, reward, terminated, truncated, info = made.step(action)
        rewards.append(reward)
        if terminated or truncated:
            return np.array(rewards), info
    raise AssertionError("the episode did not end")


def test_info_carries_the_end_the_success_and_the_reward_terms():
    cruise = gymnasium.make("papilio/Cruise-v0", duration_s=0.02)
    _, info = cruise.reset(seed=0)
    assert info == {"reason": "", "numerical_failure": False, "is_success": False,
                    "reward_level": 0.0, "reward_speed_factor": 0.0}
    _, reward, *_, info = cruise.step(np.zeros(6))
    assert reward == pytest.approx(info["reward_level"] * info["reward_speed_factor"], rel=1e-12)
    _, info = _run(cruise, np.zeros(6))
    assert info["reason"] == TIME and info["is_success"] and not info["numerical_failure"]
    _, info = _run(gymnasium.make("papilio/Cruise-v0", duration_s=1.0), np.r_[0, 0, 0, 0, 1, 1])
    assert info["reason"] == ALTITUDE and not info["is_success"]
    waypoints = gymnasium.make("papilio/Waypoints-v0", duration_s=0.5, start_spread_m_s=0,
                               targets_m=[[0.15, 0.0, 0.0], [0.3, 0.05, 0.0]])
    rewards, info = _run(waypoints, np.zeros(6))
    assert info["reason"] == COMPLETE and info["is_success"] and info["points_passed"] == 2
    assert rewards[-1] == pytest.approx(info["reward_progress"] + info["reward_finishing_bonus"],
                                        rel=1e-12)
    assert info["reward_finishing_bonus"] > 0
    vector = env.ButterflyVectorEnv(3, "waypoints", duration_s=0.01, nthread=1)
    _, info = vector.reset(seed=0)
    assert set(info) == {key for name in (*env.INFO_KEYS, "reward_progress",
                                          "reward_finishing_bonus") for key in (name, f"_{name}")}
    _, _, _, _, info = vector.step(np.zeros((3, 6)))
    assert info["reason"].shape == (3,) and info["_reason"].all()


def test_a_blow_up_ends_its_episode_as_a_numerical_failure_and_prints_nothing(
        capfd, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # where MuJoCo's default handler writes MUJOCO_LOG.TXT
    vector = env.ButterflyVectorEnv(3, "cruise", duration_s=0.05, nthread=2)
    qvel = np.repeat(vector.flights.initial_qvel()[None], 3, axis=0)
    qvel[1] = 1e12  # the second butterfly spins up at once
    vector.reset(seed=0, options={"qvel": qvel})
    observation, reward, terminated, truncated, info = vector.step(np.zeros((3, 6)))
    assert terminated.tolist() == [False, True, False] and not truncated.any()
    assert info["numerical_failure"].tolist() == [False, True, False]
    assert info["reason"][1] == NUMERICAL and reward[1] == 0.0
    assert (observation[1] == 0).all() and np.isfinite(observation).all()
    _, reward, terminated, _, info = vector.step(np.zeros((3, 6)))  # it restarts
    assert not terminated.any() and not info["numerical_failure"].any()
    single = gymnasium.make("papilio/Waypoints-v0", duration_s=0.05)
    single.reset(seed=0, options={"velocity_m_s": [1e12, 0.0, 0.0]})
    *_, terminated, truncated, info = single.step(np.zeros(6))
    assert terminated and info["numerical_failure"]
    out, err = capfd.readouterr()
    assert "WARNING" not in out + err and out == ""
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    import mujoco
    assert mujoco.get_mju_user_warning() is None  # the default handler is back


@pytest.mark.parametrize("bad, message", [
    (np.full(6, np.nan), r"holds nan at \[0\]: each of its \(6,\) commands must be a finite"),
    (np.r_[np.zeros(5), np.inf], r"holds inf at \[5\]"),
    (np.zeros((6, 1)), r"must have shape \(6,\): 6 commands .* got shape \(6, 1\)"),
    (np.zeros((2, 3)), r"must have shape \(6,\).* got shape \(2, 3\)"),
    (np.zeros(5), r"must have shape \(6,\).* got shape \(5,\)"),
    (0.5, r"must have shape \(6,\).* got shape \(\)"),
    (np.array(["0"] * 6), r"must hold real numbers in \[-1, 1\], shape \(6,\); got dtype <U1"),
])
def test_a_bad_action_raises_naming_the_shape_expected(bad, message):
    made = gymnasium.make("papilio/Cruise-v0", duration_s=0.05)
    made.reset(seed=0)
    with pytest.raises(env.EnvError, match=message):
        made.unwrapped.step(bad)
    made.step(np.zeros(6))  # the env is still usable


def test_the_vector_env_refuses_actions_of_another_shape_and_non_finite_ones():
    vector = env.ButterflyVectorEnv(4, "cruise", duration_s=0.05, nthread=1)
    vector.reset(seed=0)
    with pytest.raises(env.EnvError, match=r"must have shape \(4, 6\): one row per butterfly"
                                           r" \(4\), 6 commands .* got shape \(6, 4\)"):
        vector.step(np.zeros((6, 4)))
    with pytest.raises(env.EnvError, match=r"got shape \(24,\)"):
        vector.step(np.zeros(24))
    with pytest.raises(env.EnvError, match=r"got shape \(6,\)"):
        vector.step(np.zeros(6))  # not broadcast
    actions = np.zeros((4, 6))
    actions[2, 3] = -np.inf
    with pytest.raises(env.EnvError, match=r"holds -inf at \[2, 3\]"):
        vector.step(actions)


def test_finite_actions_out_of_range_are_clipped_to_the_action_space():
    made = gymnasium.make("papilio/Cruise-v0", duration_s=0.05)
    made.reset(seed=0)
    made.step(np.zeros(6))
    twin = copy.deepcopy(made)
    far = np.array([5.0, -3.0, 2.0, -1.5, 9.0, 1.0])
    one = made.step(far)
    two = twin.step(np.clip(far, -1, 1))
    np.testing.assert_array_equal(one[0], two[0])
    assert one[1] == two[1]


def test_a_single_env_refuses_to_step_an_ended_episode():
    made = env.ButterflyEnv("cruise", duration_s=0.002)
    with pytest.raises(env.EnvError, match=r"call reset\(\) before the first step"):
        made.step(np.zeros(6))
    made.reset(seed=0)
    made.step(np.zeros(6))
    *_, truncated, _ = made.step(np.zeros(6))
    assert truncated
    with pytest.raises(env.EnvError, match=r"the episode has ended .* call reset\(\)"):
        made.step(np.zeros(6))
    made.reset()
    made.step(np.zeros(6))


def _steps(made, actions):
    return [made.step(action)[:2] for action in actions]


@pytest.mark.parametrize("copier", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))],
                         ids=["deepcopy", "pickle"])
def test_envs_copy_and_pickle_and_the_copy_flies_on_from_the_same_state(copier):
    rng = np.random.default_rng(0)
    made = gymnasium.make("papilio/Waypoints-v0", duration_s=0.1)
    made.reset(seed=4)
    _steps(made, rng.uniform(-1, 1, (5, 6)))
    twin = copier(made)
    actions = rng.uniform(-1, 1, (5, 6))
    for (a, ra), (b, rb) in zip(_steps(made, actions), _steps(twin, actions)):
        np.testing.assert_array_equal(a, b)
        assert ra == rb
    # the seeded generator travels too: the next random starts agree
    np.testing.assert_array_equal(made.reset()[0], twin.reset()[0])
    vector = env.ButterflyVectorEnv(3, "waypoints", duration_s=0.004, nthread=1)
    vector.reset(seed=1)
    _steps(vector, rng.uniform(-1, 1, (4, 3, 6)))  # past an autoreset
    other = copier(vector)
    actions = rng.uniform(-1, 1, (6, 3, 6))
    for (a, ra), (b, rb) in zip(_steps(vector, actions), _steps(other, actions)):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(ra, rb)


def test_close_frees_the_batch_and_a_closed_env_says_so():
    vector = env.ButterflyVectorEnv(2, "cruise", duration_s=0.05, render_mode="rgb_array",
                                    width=32, height=24)
    vector.reset(seed=0)
    vector.render()
    batch = weakref.ref(vector.sim)
    vector.close()
    gc.collect()
    assert batch() is None and vector._frames is None
    vector.close()  # again: nothing
    with pytest.raises(env.EnvError, match="the env is closed"):
        vector.step(np.zeros((2, 6)))
    made = gymnasium.make("papilio/Cruise-v0", duration_s=0.05)
    made.reset(seed=0)
    made.close()
    with pytest.raises(env.EnvError, match="the env is closed"):
        made.unwrapped.step(np.zeros(6))


def test_rgb_array_draws_the_course():
    near = [[0.08, 0.0, 0.0], [0.3, 0.0, 0.0]]  # the first point beside the butterfly
    made = gymnasium.make("papilio/Waypoints-v0", render_mode="rgb_array", width=240,
                          height=180, targets_m=near)
    made.reset(seed=0)
    drawn = made.render().astype(int)
    vector = made.unwrapped.vector
    vector.ntarget, ntarget = 0, vector.ntarget  # as if it flew no course
    bare = made.render().astype(int)
    vector.ntarget = ntarget
    orange = (drawn[..., 0] > drawn[..., 2] + 60) & ~(bare[..., 0] > bare[..., 2] + 60)
    assert orange.sum() > 100  # the next point's sphere


def test_importing_mujoco_first_still_renders_offscreen_without_a_display():
    script = ("import mujoco, gymnasium\nimport papilio.env\n"
              "made = gymnasium.make('papilio/Cruise-v0', render_mode='rgb_array', width=32,"
              " height=24)\nmade.reset(seed=0)\nprint(made.render().shape)\n")
    environ = {k: v for k, v in os.environ.items()
               if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL", "PYOPENGL_PLATFORM")}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            env=environ, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "(24, 32, 3)"


def test_human_rendering_without_a_display_says_what_to_do(monkeypatch):
    monkeypatch.setattr(env, "has_display", lambda: False)
    with pytest.raises(env.EnvError, match="needs a display .* use 'rgb_array', or run under"):
        gymnasium.make("papilio/Cruise-v0", render_mode="human")


def test_stable_baselines3s_checker_if_it_is_installed():
    checker = pytest.importorskip(
        "stable_baselines3.common.env_checker",
        reason="stable-baselines3 needs torch, which the test extras leave out")
    for env_id in env.ENVS:
        checker.check_env(gymnasium.make(env_id, duration_s=0.05).unwrapped)
