"""papilio.env: the gymnasium environments."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker

from papilio import env
from papilio.compiled import drive
from papilio.config import factory, fast
from papilio.config import schema as config
from papilio.flight import course

from test_env_twin import python_twin

COURSE = [[0.3, 0.0, 0.0], [0.6, 0.1, 0.0], [0.8, 0.3, 0.0]]


@pytest.mark.parametrize("env_id", sorted(env.ENVS))
def test_the_registered_environments_pass_gymnasiums_checker(env_id):
    """Rendering aside (the human viewer needs a display: test_env_display.py
    checks both render modes under Xvfb); rgb_array's frames by the passive checker."""
    made = gymnasium.make(env_id, duration_s=0.05)
    check_env(made.unwrapped, skip_render_check=True)
    observation, _ = made.reset(seed=3)
    assert observation.shape == made.observation_space.shape
    assert made.action_space.shape == (6,)
    rendering = gymnasium.make(env_id, duration_s=0.05, render_mode="rgb_array", width=64,
                               height=48)
    rendering.reset(seed=0)
    env_render_passive_checker(rendering.unwrapped)
    rendering.close()


def test_rgb_array_renders_the_butterfly():
    made = gymnasium.make("papilio/Cruise-v0", render_mode="rgb_array", width=160, height=120)
    made.reset(seed=0)
    frame = made.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image
    made.close()


def test_a_zero_action_flies_the_compiled_paths_flapping_only_flight():
    """Action 0 is the unmodulated curve: the env's episode is the compiled
    drive's flapping-only flight over the same course, to the step."""
    vector = env.ButterflyVectorEnv(2, "waypoints", duration_s=1.0, targets_m=COURSE, nthread=1,
                                    start_spread_m_s=0)
    vector.reset(seed=0)
    steps, ended = 0, np.zeros(2, dtype=bool)
    rewards = np.zeros(2)
    while not ended.all():
        _, reward, terminated, truncated, _ = vector.step(np.zeros((2, 6)))
        rewards += reward * ~ended
        steps += 1
        ended |= terminated | truncated
    state = vector._plugin[0, vector._state]
    rc = vector.run_config
    butterfly, curve = factory.build(rc)
    flights = factory.flights_of(rc, butterfly, curve)
    compiled = drive.CompiledFlights(flights, fitness_name="waypoints", nthread=1).run(n=1)
    assert int(state[drive.STEPS]) == compiled.steps[0]
    reached = state[drive.WEIGHTS + len(env.ACTIONS):][:3]
    np.testing.assert_array_equal(reached, compiled.course_reached_s[0])
    # the rewards telescope: the progress at the end (0 at the start), plus the bonus
    passed = int(np.isfinite(reached).sum())
    bonus = (rc.flight.duration_s - reached[-1]) / rc.flight.duration_s if passed == 3 else 0.0
    progress = vector._plugin[:, vector._state.start + drive.PROGRESS]
    np.testing.assert_allclose(rewards, progress + bonus, atol=1e-12)
    np.testing.assert_array_equal(progress, vector.task.progress(python_twin(vector)[1]))
    assert passed >= 1 and rewards[0] >= 1


def test_each_env_draws_its_own_course_and_the_seed_repeats_them():
    vector = env.ButterflyVectorEnv(3, "waypoints", duration_s=0.1, nthread=1)
    vector.reset(seed=7)
    first = vector._points().copy()
    assert not np.allclose(first[0], first[1])
    vector.reset(seed=7)
    np.testing.assert_array_equal(vector._points(), first)
    legs = np.linalg.norm(np.diff(np.concatenate([np.zeros((3, 1, 3)), first], axis=1), axis=1),
                          axis=2)
    assert legs.min() >= course.LEG_M[0] and legs.max() <= (
        np.hypot(course.LEG_M[1], course.CLIMB_M) + 1e-12)


def test_the_vector_env_resets_an_ended_butterfly_on_the_next_step():
    vector = env.ButterflyVectorEnv(2, "cruise", duration_s=0.004, nthread=1)
    vector.reset(seed=0)
    for _ in range(4):
        observation, reward, terminated, truncated, _ = vector.step(np.zeros((2, 6)))
    assert truncated.all() and not terminated.any()  # 4 steps of 1 ms: the flight time
    observation, reward, terminated, truncated, _ = vector.step(np.ones((2, 6)))
    assert (reward == 0).all() and not (terminated | truncated).any()  # the reset step
    assert vector._time.ravel().max() == 0.0
    np.testing.assert_allclose(observation, vector._observe())


def test_actions_map_onto_the_command_ranges():
    """papilio.drive maps each action from [-1, 0] and [0, 1] onto [low, nominal] and
    [nominal, high] of its command (here without the envs' stroke rate limits)."""
    table = {"preset": "swallowtail", "flight": {"duration_s": 0.01, "altitude_limit_m": 0.3},
             "controller": {"flap_amplitude_range": [0.6, 1.6]}, "task": {"name": "cruise"}}
    vector = env.ButterflyVectorEnv(1, "cruise", run_config=fast.apply(config.from_dict(table)),
                                    nthread=1)
    low, high = vector.run_config.butterfly.feather_range_rad
    offset = vector.run_config.controller.flap_offset_range_rad
    state = vector._plugin[0, vector._state]
    for action, feathering, offsets, amplitude in (
            ([-1, 1, -1, 1, -1, -1], [low, high], offset, [0.6, 0.6]),
            ([0.5, -0.5, 0, 0, 0, 0], [0.5 * high, 0.5 * low], [0, 0], [1, 1]),
            ([-5, 5, -3, 3, -2, -2], [low, high], offset, [0.6, 0.6])):  # clipped
        vector.reset(seed=0)
        vector.step(np.array([action], dtype=float))
        state = vector._plugin[0, vector._state]
        np.testing.assert_allclose(state[drive.FEATHER], feathering, rtol=1e-15)
        np.testing.assert_allclose(state[drive.OFFSET][[1, 3]], offsets, rtol=1e-15)
        np.testing.assert_allclose(state[drive.AMPLITUDE][[1, 3]], amplitude, rtol=1e-15)


def test_bad_arguments_are_refused():
    with pytest.raises(env.EnvError, match="unknown task 'hover'"):
        env.ButterflyVectorEnv(1, "hover")
    with pytest.raises(env.EnvError, match="num_envs must be an integer >= 1"):
        env.ButterflyVectorEnv(0, "cruise")
    with pytest.raises(env.EnvError, match="targets_m is a course"):
        env.ButterflyVectorEnv(1, "cruise", targets_m=COURSE)
    with pytest.raises(env.EnvError, match="render_mode must be None, 'rgb_array' or 'human'"):
        env.ButterflyEnv("cruise", render_mode="depth_array")
    with pytest.raises(env.EnvError, match="the vector env's render_mode must be None or"):
        env.ButterflyVectorEnv(2, "cruise", render_mode="human")
    with pytest.raises(env.EnvError, match="start_spread_m_s must be a number >= 0"):
        env.ButterflyVectorEnv(1, "cruise", start_spread_m_s=-0.1)
    with pytest.raises(env.EnvError, match="max_episode_steps must be an integer >= 1"):
        env.ButterflyVectorEnv(1, "cruise", max_episode_steps=0)


def test_the_vector_env_flies_a_config_given_in_place_of_its_own():
    """The fast mode by default (two steps a control period, the corrections); a
    config of the same shape at four paper steps without them, as given."""
    import dataclasses

    from papilio.config import fast
    default = env.ButterflyVectorEnv(2, "cruise")
    assert default.control_steps == 2 and default.run_config.aero.momentum
    own = default.run_config
    given = dataclasses.replace(
        own, flight=dataclasses.replace(own.flight, dt_s=4 * fast.FAST_DT_S / fast.FAST_MULTIPLE),
        aero=dataclasses.replace(own.aero, pose="step", momentum=False))
    other = env.ButterflyVectorEnv(2, "cruise", run_config=given)
    assert other.control_steps == 3 and other.run_config is given
    other.reset(seed=0)
    observation, *_ = other.step(np.zeros((2, len(env.ACTIONS))))
    assert np.isfinite(observation).all()


def _episode(vector):
    """Step vector's one butterfly with action 0 from a reset to its episode's end:
    (rewards, speeds) of each step, the forward speed at its end, m/s."""
    vector.reset(seed=0)
    rewards, speeds, ended = [], [], False
    while not ended:
        _, reward, terminated, truncated, _ = vector.step(np.zeros((1, 6)))
        forward, _ = vector.flights.com_velocity_xz(np.array(vector._qpos),
                                                     np.array(vector._qvel))
        rewards.append(reward[0])
        speeds.append(forward[0])
        ended = terminated[0] or truncated[0]
    return np.array(rewards), np.array(speeds)


def _compiled(vector, fitness_name):
    rc = vector.run_config
    butterfly, curve = factory.build(rc)
    return drive.CompiledFlights(factory.flights_of(rc, butterfly, curve),
                                 fitness_name=fitness_name, cruise=rc.cruise, nthread=1).run(n=1)


def test_cruise_rewards_are_the_fitness_level_fraction_each_step_weighted_by_its_speed():
    """Each step's reward over its speed factor 1 / (1 + ((u - u_target) / u_tol)^2),
    summed, is the cruise fitness's level fraction of the same flight."""
    vector = env.ButterflyVectorEnv(1, "cruise", duration_s=0.3, nthread=1, start_spread_m_s=0)
    rewards, speeds = _episode(vector)
    cruise = vector.run_config.cruise
    factor = 1.0 / (1.0 + ((speeds - cruise.target_speed_m_s) / cruise.speed_tolerance_m_s) ** 2)
    terms = factory.fitness_of(vector.run_config).factors(_compiled(vector, "cruise"))
    assert len(rewards) == 300 and terms["level_fraction"][0] > 0.9
    np.testing.assert_allclose((rewards / factor).sum(), terms["level_fraction"][0], rtol=1e-12)


def test_waypoints_rewards_sum_to_the_fitness_h_of_a_course_passed_whole():
    vector = env.ButterflyVectorEnv(1, "waypoints", duration_s=0.5, nthread=1,
                                    targets_m=[[0.15, 0.0, 0.0], [0.3, 0.05, 0.0]],
                                    start_spread_m_s=0)
    rewards, _ = _episode(vector)
    record = _compiled(vector, "waypoints")
    assert record.terminated == ["course_complete"]
    assert len(rewards) == -(-record.steps[0] // vector.control_steps)  # its last period
    h = factory.fitness_of(vector.run_config).flight_fitness(record)[0]
    assert h > 2
    np.testing.assert_allclose(rewards.sum(), h, rtol=1e-12)


def test_the_env_takes_rewards_and_ends_from_the_drive_and_the_task():
    """No copy of a fitness formula, constant or status code in papilio.env: the drive
    computes the rewards (tests/test_env_twin.py holds them to the tasks'), from the
    config's cruise parameters and flight time."""
    import dataclasses
    import pathlib

    from papilio.tasks import fitness
    source = "".join(path.read_text() for path in pathlib.Path(env.__file__).parent.glob("*.py"))
    assert "class ButterflyVectorEnv" in source
    for copied in ("target_speed", "speed_tolerance", "1.0 / (1.0 +", "np.clip(1.0 -",
                   "/ self._legs", "duration_s - last", "Status.COMPLETE", "status != 0",
                   "task == \"cruise\"", "task == \"waypoints\""):
        assert copied not in source, copied
    own = env.run_config_for("cruise", duration_s=0.02)
    cruise = fitness.CruiseParams(target_speed_m_s=0.5, speed_tolerance_m_s=0.1)
    vector = env.ButterflyVectorEnv(1, "cruise", nthread=1,
                                    run_config=dataclasses.replace(own, cruise=cruise))
    vector.reset(seed=0)
    for _ in range(5):
        _, reward, _, _, info = vector.step(np.zeros((1, 6)))
    forward, _ = vector.flights.com_velocity_xz(np.array(vector._qpos), np.array(vector._qvel))
    factor = fitness.Cruise(cruise, duration_s=0.02, dt_s=1e-3, mass_kg=3e-4).speed_factor(
        forward)
    np.testing.assert_allclose(info["reward_speed_factor"], factor, rtol=1e-12)
    np.testing.assert_allclose(info["reward_level"], 1e-3 / 0.02, rtol=1e-9)  # level, 1 ms
    np.testing.assert_allclose(reward, factor * 1e-3 / 0.02, rtol=1e-9)


@pytest.mark.parametrize("task", ["cruise", "waypoints", "follow"])
def test_the_single_env_steps_as_the_vector_env_of_one(task):
    """ButterflyEnv keeps its one butterfly's bookkeeping in Python scalars: the same
    observations, rewards, ends and info as the vector env's, through the flight time,
    max_episode_steps, leaving the band and a body too fast."""
    arguments = dict(duration_s=0.03, max_episode_steps=25 if task == "follow" else None,
                     targets_m=COURSE if task == "waypoints" else None)
    single = env.ButterflyEnv(task, **arguments)
    vector = env.ButterflyVectorEnv(1, task, nthread=1, **arguments)
    rng = np.random.default_rng(1)
    starts = [None, {"velocity_m_s": [0.5, 0.0, -60.0]}, {"velocity_m_s": [150.0, 0.0, 0.0]}]
    reasons = set()
    for seed, options in enumerate(starts):
        observed, info = single.reset(seed=seed, options=options)
        expected, expected_info = vector.reset(seed=seed, options=options)
        np.testing.assert_array_equal(observed, expected[0])
        ended = False
        while not ended:
            action = rng.uniform(-1, 1, 6).astype(np.float32) if options is None else np.zeros(
                6, dtype=np.float32)  # the fast starts: leaving the band, too fast
            got = single.step(action)
            want = vector.step(action[None])
            np.testing.assert_array_equal(got[0], want[0][0])
            assert got[1] == want[1][0] and type(got[1]) is float
            assert (got[2], got[3]) == (bool(want[2][0]), bool(want[3][0]))
            assert got[4] == {key: value[0].item() for key, value in want[4].items()
                              if not key.startswith("_")}
            ended = got[2] or got[3]
        reasons.add(got[4]["reason"])
    assert reasons == {"time" if task != "follow" else "max_episode_steps", "altitude",
                       "numerical_failure"}, reasons
