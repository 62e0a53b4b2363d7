"""The tasks (papilio.tasks.task): each owns its observation, fitness, step reward,
termination and start, with the fitnesses' formulas written once."""

import numpy as np
import pytest

from papilio.compiled import drive
from papilio.control import signals
from papilio.flight import course
from papilio.flight.params import ALTITUDE, COMPLETE, NUMERICAL, TIME, FlightParams
from papilio.tasks import fitness, registry, task


def _snapshot(velocity=np.zeros((2, 3)), **course_):
    velocity = np.asarray(velocity, float)
    return task.Snapshot(velocity[:, 0], np.zeros(len(velocity)), **course_)


def test_the_registry_holds_one_instance_of_each_task():
    assert list(registry.TASKS) == ["cruise", "waypoints", "gust", "follow"]
    cruise, waypoints, gust, follow = registry.TASKS.values()
    assert isinstance(cruise, task.CruiseTask) and isinstance(waypoints, task.WaypointsTask)
    assert isinstance(gust, task.CruiseTask) and gust.gust and not cruise.gust
    assert isinstance(follow, task.FollowTask)
    assert [t.fitness for t in registry.TASKS.values()] == ["cruise", "waypoints", "cruise",
                                                            "follow"]
    assert waypoints.course and not cruise.course and not gust.course
    assert follow.course and follow.moving and not waypoints.moving
    assert follow.inputs == waypoints.inputs
    assert cruise.inputs == signals.DEFAULT_INPUTS and cruise.outputs == signals.SHARED_OUTPUTS
    assert waypoints.inputs == task.BODY_INPUTS + task.TARGET_INPUTS
    assert gust.inputs == task.BODY_INPUTS and gust.outputs == task.PER_SIDE_OUTPUTS
    assert set(waypoints.inputs) <= set(signals.INPUTS)
    assert registry.DEFAULT_GUST == task.GustTask.default_gust
    cruise_params = fitness.CruiseParams()
    assert isinstance(cruise.make_fitness(FlightParams(), cruise_params, 3e-4), fitness.Cruise)
    with pytest.raises(fitness.FitnessError, match="needs a course"):
        waypoints.make_fitness(FlightParams(), cruise_params, 3e-4)


def test_each_task_ends_its_episodes_on_the_drives_statuses_it_names():
    """Waypoints ends on every status the drive stops a flight on, the cruise tasks on
    all but a course's completion; the flight time only truncates."""
    for status, (reason, _) in drive.STATUS_REASONS.items():
        assert registry.TASKS["waypoints"].terminates(reason) == (status != drive.Status.FLYING)
        for name in ("cruise", "gust"):
            assert registry.TASKS[name].terminates(reason) == (
                status not in (drive.Status.FLYING, drive.Status.COMPLETE))
    assert registry.TASKS["cruise"].ends == {ALTITUDE, NUMERICAL}
    assert not registry.TASKS["waypoints"].terminates(TIME)
    assert registry.TASKS["waypoints"].terminates(COMPLETE)


def test_the_speed_factor_is_written_once_and_the_cruise_reward_uses_it(monkeypatch):
    score = fitness.Cruise(fitness.CruiseParams(target_speed_m_s=1.5, speed_tolerance_m_s=0.5),
                           duration_s=2.0, dt_s=1e-3, mass_kg=3e-4)
    np.testing.assert_allclose(score.speed_factor(np.array([1.5, 2.0, 0.5])), [1.0, 0.5, 0.2])
    now = _snapshot(velocity=[[1.0, 0, 0.3], [1.5, 0, -0.2]])
    reward = registry.TASKS["cruise"].step_reward(score, np.array([0.1, 0.2]),
                                                  np.array([0.102, 0.2]), now)
    # the step's level time / T x 1 / (1 + ((u - 1.5) / 0.5)^2)
    np.testing.assert_allclose(reward, [0.002 / 2.0 * 0.5, 0.0], atol=1e-15)
    monkeypatch.setattr(fitness.Cruise, "speed_factor", lambda self, speed: 3.0 + 0 * speed)
    np.testing.assert_allclose(registry.TASKS["gust"].step_reward(
        score, np.zeros(2), np.full(2, 0.002), now), [0.003, 0.003])


def test_the_waypoints_progress_and_bonus_are_written_once():
    # passed 0 at 0.25 m of a 1 m leg; passed 1 past its point; passed both
    np.testing.assert_allclose(fitness.course_progress(
        np.array([0, 1, 2]), np.array([0.25, 3.0, np.inf]), np.array([1.0, 1.0, 1.0]), 2),
        [0.75, 1.0, 2.0])
    np.testing.assert_allclose(fitness.finishing_bonus(
        np.array([1, 2]), np.array([np.nan, 4.0]), 2, 10.0), [0.0, 0.6])
    points = np.array([[[1.0, 0, 0], [1.0, 1.0, 0]]] * 2)
    now = _snapshot(passed=np.array([0, 2]),
                    distance_m=np.array([0.75, 0.0]), legs_m=course.legs(points),
                    last_reached_s=np.array([np.nan, 4.0]))
    waypoints = registry.TASKS["waypoints"]
    progress = waypoints.progress(now)
    np.testing.assert_allclose(progress, [0.25, 2.0])
    score = fitness.Waypoints(course.Course(((1.0, 0, 0), (1.0, 1.0, 0))), duration_s=10.0)
    np.testing.assert_allclose(waypoints.step_reward(score, np.array([0.0, 1.5]), progress, now),
                               [0.25, 0.5 + 0.6])


def test_the_waypoints_task_starts_each_episode_on_its_own_course_or_the_fixed_one():
    waypoints = registry.TASKS["waypoints"]
    drawn = waypoints.episode_start(np.random.default_rng(4), 3, 2).points_m
    assert drawn.shape == (3, 2, 3) and not np.allclose(drawn[0], drawn[1])
    rng = np.random.default_rng(4)
    np.testing.assert_array_equal(drawn[1], [course.draw(rng, 2) for _ in range(2)][1])
    fixed = np.array([[0.3, 0.0, 0.0]])
    np.testing.assert_array_equal(waypoints.episode_start(rng, 2, 1, fixed).points_m,
                                  [fixed, fixed])
    assert registry.TASKS["cruise"].episode_start(rng, 2) == task.Start()


def test_training_starts_are_the_tasks_and_pair_every_course_with_every_start():
    params = registry.TaskParams(name="waypoints", targets_m=((0.3, 0, 0), (0.6, 0, 0)),
                                 training_courses=2, training_starts=3)
    flight = FlightParams()
    start = registry.TASKS["waypoints"].training_start(params, flight)
    assert start.points_m.shape == (6, 2, 3) and start.velocity_m_s.shape == (6, 3)
    np.testing.assert_array_equal(start.points_m[:3], np.repeat(
        course.draws(0, 2, 2)[:1], 3, axis=0))
    points, velocities = params.training_conditions(flight)
    np.testing.assert_array_equal(points, start.points_m)
    np.testing.assert_array_equal(velocities, start.velocity_m_s)
    alone = registry.TaskParams(training_starts=2)  # no task: the starts alone
    assert alone.training_points() is None
    assert alone.training_conditions(flight)[1].shape == (2, 3)
    assert registry.TASKS["cruise"].training_courses(params) is None
