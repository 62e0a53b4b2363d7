"""Tasks (papilio.tasks.registry) and courses (papilio.flight.course): fitness, termination,
observations, the compiled path against the Python path, and bad input."""

import dataclasses
import json
import math

import numpy as np
import pytest

from papilio import cli
from papilio.compiled import drive
from papilio.config import schema as config
from papilio.config import factory
from papilio.control import controllers
from papilio.flight import course
from papilio.flight.flights import Flights
from papilio.flight.params import COMPLETE, NUMERICAL
from papilio.flight.record import DISCARD, FlightRecord
from papilio.tasks import fitness, registry as tasks

COURSE = ((0.3, 0.0, 0.0), (0.6, 0.05, 0.0), (0.9, 0.1, 0.0))


def _waypoints(duration_s=1.0, targets=COURSE):
    rc = config.from_dict({"preset": "swallowtail", "flight": {"duration_s": duration_s}})
    return tasks.apply(rc, "waypoints", targets)


def test_a_course_is_walked_in_order_within_its_radius():
    progress = course.Progress(2, course.Course(((1.0, 0, 0), (1.0, 1.0, 0)), radius_m=0.1))
    # flight 0 goes through the second point first, then the first, then the second
    track0 = np.array([[1.0, 1.0, 0], [0.5, 0.5, 0], [0.95, 0.0, 0], [1.0, 0.5, 0],
                       [1.0, 0.95, 0]])
    track1 = np.array([[0.0, 0, 0], [0.5, 0, 0], [0.8, 0, 0], [0.85, 0, 0], [0.8, 0, 0]])
    done = progress.walk(np.arange(2), np.stack([track0, track1]), first_step=10, dt_s=0.01)
    np.testing.assert_allclose(progress.reached_s[0], [0.13, 0.15])  # steps 13 and 15
    assert np.isnan(progress.reached_s[1]).all()
    assert done.tolist() == [5, 6]  # flight 0 passed its last point at the chunk's 5th step
    assert progress.next.tolist() == [2, 0]
    assert progress.closest_m[1] == pytest.approx(0.15)  # its closest approach, at 0.85 m
    assert progress.closest_m[0] == math.inf
    # a look ahead keeps nothing; a limit stops the walk there
    ahead = course.Progress(1, progress.course)
    assert ahead.walk(np.arange(1), track0[None], 0, 0.01, commit=False).tolist() == [5]
    assert ahead.next.tolist() == [0]
    ahead.walk(np.arange(1), track0[None], 0, 0.01, limit=np.array([3]))
    assert ahead.next.tolist() == [1]


def test_the_waypoints_fitness_counts_points_closeness_and_time():
    points = course.Course(((1.0, 0, 0), (1.0, 1.0, 0)))
    score = fitness.Waypoints(points, duration_s=10.0)
    record = FlightRecord(
        time_s=np.zeros(0), qpos=np.zeros((3, 0, 1)), com_m=np.zeros((3, 0, 3)),
        velocity_m_s=np.zeros((3, 0, 3)), pitch_rad=np.zeros((3, 0)),
        flap_rad=np.zeros((3, 0, 2)), feather_rad=np.zeros((3, 0, 2)), flap_target_rad=np.zeros(0),
        feather_target_rad=np.zeros((3, 0, 2)), aero_force_n=np.zeros((3, 0, 3)),
        final_com_m=np.zeros((3, 3)), final_pitch_rad=np.zeros(3), steps=np.ones(3, int),
        score=np.zeros(3), terminated=["time", "course_complete", "numerical_failure"],
        failure=["", "", "x"], dt_s=1e-3,
        course_reached_s=np.array([[2.0, np.nan], [2.0, 4.0], [np.nan, np.nan]]),
        course_closest_m=np.array([0.25, np.inf, 0.5]))
    # one point and 3/4 of the way to the next (leg 1 m); both and 6 s to spare; a failure
    np.testing.assert_allclose(score.flight_fitness(record), [1.75, 2.6, -np.inf])
    assert score.figures(record, 1) == {"passed": 2, "points": 2, "closest_to_next_m": None,
                                          "reached_s": [2.0, 4.0]}


def test_the_compiled_path_flies_a_course_as_the_python_path():
    rc = _waypoints()
    butterfly, curve = factory.build(rc)
    flights = factory.flights_of(rc, butterfly, curve)
    weights = np.random.default_rng(3).normal(0, 0.3, (4, rc.controller.nweight))
    network = controllers.make(rc.controller, weights, butterfly.butterfly.feather_range_rad)
    score = factory.fitness_of(rc)
    python = flights.run(4, network, score=score, sink=DISCARD)
    compiled = drive.CompiledFlights(flights, rc.controller, "waypoints", nthread=1).run(weights)
    assert compiled.terminated == python.terminated
    assert compiled.steps.tolist() == python.steps.tolist()
    np.testing.assert_allclose(compiled.course_reached_s, python.course_reached_s, atol=1e-12)
    np.testing.assert_allclose(compiled.course_closest_m, python.course_closest_m, atol=1e-9)
    h = score.flight_fitness(python)
    np.testing.assert_allclose(score.flight_fitness(compiled), h, atol=1e-9)
    assert np.isfinite(python.course_reached_s).any()  # some pass a point


def test_a_flight_ends_on_the_step_it_passes_its_last_point():
    plain = _waypoints(duration_s=0.3)
    butterfly, curve = factory.build(plain)
    free = Flights(butterfly, curve, plain.flight, nthread=1).run(1)
    # a single point on the flapping-only flight's own track, 0.2 s in
    point = tuple(free.com_m[0, 200])
    rc = _waypoints(duration_s=0.3, targets=(point,))
    flights = factory.flights_of(rc, butterfly, curve)
    python = flights.run(1, sink=DISCARD)
    compiled = drive.CompiledFlights(flights, fitness_name="waypoints").run(n=1)
    assert python.terminated == compiled.terminated == [COMPLETE]
    assert python.steps.tolist() == compiled.steps.tolist()
    end = python.steps[0] * rc.flight.dt_s
    assert end < 0.2 and python.course_reached_s[0, 0] == pytest.approx(end)
    distance = np.linalg.norm(free.com_m[0] - np.array(point), axis=1)
    first = np.flatnonzero(distance <= 0.1)[0]  # the first 1 ms sample within the radius
    assert (first - 1) * 1e-3 < end <= first * 1e-3


def test_the_controller_sees_the_next_point_from_the_body():
    seen = []

    class Spy:
        closed_loop = True
        observes_velocity = False

        def __call__(self, observation):
            seen.append(observation)
            return np.zeros(len(observation.flight))

    # half a metre ahead, the body pitched 30 degrees nose up: the point lies below its nose
    rc = _waypoints(duration_s=0.002, targets=((0.5, 0.0, 0.0),))
    rc = dataclasses.replace(rc, flight=dataclasses.replace(rc.flight,
                                                            initial_pitch_rad=math.radians(30)))
    butterfly, curve = factory.build(rc)
    factory.flights_of(rc, butterfly, curve).run(1, Spy(), sink=DISCARD)
    first = seen[0]
    assert first.target_distance_m[0] == pytest.approx(0.5, abs=1e-12)
    assert first.target_forward[0] == pytest.approx(math.cos(math.radians(30)), abs=1e-12)
    assert first.target_up[0] == pytest.approx(-0.5, abs=1e-12)
    assert abs(first.target_left[0]) < 1e-12


def test_the_gust_task_holds_course_and_altitude_on_both_paths():
    rc = tasks.apply(config.from_dict({"preset": "swallowtail", "flight": {"duration_s": 0.3}}),
                     "gust")
    assert rc.aero.gust == tasks.DEFAULT_GUST
    assert rc.cruise.course_tolerance_m == tasks.GUST_COURSE_TOLERANCE_M
    assert rc.controller.per_side and rc.optimize.fitness == "cruise"
    narrow = dataclasses.replace(rc, cruise=dataclasses.replace(rc.cruise,
                                                                course_tolerance_m=1e-4))
    for setting in (rc, narrow):
        butterfly, curve = factory.build(setting)
        flights = factory.flights_of(setting, butterfly, curve)
        weights = np.random.default_rng(2).normal(0, 0.3, (2, setting.controller.nweight))
        network = controllers.make(setting.controller, weights,
                                   butterfly.butterfly.feather_range_rad)
        score = factory.fitness_of(setting)
        python = flights.run(2, network, score=score, sink=DISCARD, power=True)
        compiled = drive.CompiledFlights(flights, setting.controller, "cruise",
                                         setting.cruise, nthread=1).run(weights)
        np.testing.assert_allclose(compiled.score, python.score, atol=1e-12)
        if setting is narrow:  # a 0.1 mm course: the flights leave it at once
            assert python.score.max() < 0.5 * rc.flight.duration_s


@pytest.mark.parametrize("text, message", [
    (None, "cannot read the targets file"),
    ("1,2\n", ":1: a point needs 3 numbers x, y, z"),
    ("x,y,z\n0,0,0\n1,a,2\n", ":3: x, y, z must be numbers"),
    ("0,0,nan\n", "is not finite"),
    ("# nothing\n", "holds no points"),
])
def test_a_bad_targets_file_is_refused_and_nothing_written(tmp_path, capsys, text, message):
    targets = tmp_path / "course.csv"
    if text is not None:
        targets.write_text(text)
    out = tmp_path / "run"
    code = cli.main(["optimize", "--task", "waypoints", "--targets", str(targets), "--out",
                     str(out), "--quiet"])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("argv, message", [
    (["--task", "dance"], "unknown task 'dance'; choose one of: none, cruise, waypoints, gust"),
    (["--task", "waypoints"], "the waypoints task: task.targets_m must hold 1 to 256 points"),
    (["--targets", "x.csv"], "--targets gives the waypoints task's course: add --task"),
])
def test_bad_task_options_are_refused(tmp_path, capsys, argv, message):
    out = tmp_path / "run"
    assert cli.main(["optimize", *argv, "--out", str(out), "--quiet"]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_weights_trained_for_another_task_are_refused(tmp_path, capsys):
    targets = tmp_path / "course.csv"
    targets.write_text("x,y,z\n0.3,0,0\n")
    run = tmp_path / "trained"
    assert cli.main(["optimize", "--preset", "swallowtail", "--task", "waypoints", "--targets",
                     str(targets), "--duration", "0.05", "--particles", "2", "--iterations",
                     "1", "--optimizer", "cmaes", "--out", str(run), "--quiet"]) == 0
    trained = config.load(run / "config.toml")
    assert trained.task.name == "waypoints" and trained.task.targets_m == ((0.3, 0.0, 0.0),)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["best_course"]["points"] == 1
    out = tmp_path / "fly"
    assert cli.main(["fly", "--weights", str(run), "--task", "gust", "--out", str(out),
                     "--quiet"]) == 2
    assert "trained for task 'waypoints', not 'gust'" in capsys.readouterr().err
    assert not out.exists()
    assert cli.main(["fly", "--weights", str(run), "--task", "waypoints", "--out", str(out),
                     "--quiet"]) == 0
    assert json.loads((out / "summary.json").read_text())["course"]["points"] == 1


def test_target_inputs_need_a_course():
    with pytest.raises(config.ConfigError, match="controller input 'target_left' needs a course"):
        config.from_dict({"controller": {"kind": "mlp", "inputs": ["pitch", "target_left"]}})


def test_each_flight_may_fly_its_own_course_on_both_paths():
    rc = _waypoints(duration_s=0.8)
    butterfly, curve = factory.build(rc)
    flights = factory.flights_of(rc, butterfly, curve)
    points = course.draws(seed=4, count=3, points=len(COURSE))
    weights = np.random.default_rng(8).normal(0, 0.3, (3, rc.controller.nweight))
    network = controllers.make(rc.controller, weights, butterfly.butterfly.feather_range_rad)
    python = flights.run(3, network, sink=DISCARD, course_points=points)
    compiled = drive.CompiledFlights(flights, rc.controller, "waypoints", nthread=1).run(
        weights, course_points=points)
    np.testing.assert_array_equal(compiled.course_points_m, points)
    np.testing.assert_allclose(compiled.course_reached_s, python.course_reached_s, atol=1e-12)
    assert compiled.steps.tolist() == python.steps.tolist()
    score = factory.fitness_of(rc)
    np.testing.assert_allclose(score.flight_fitness(compiled), score.flight_fitness(python),
                               atol=1e-9)
    # the legs of each flight's own course set its closeness term
    one = dataclasses.replace(python, course_points_m=None)
    assert not np.allclose(score.flight_fitness(one), score.flight_fitness(python))


def test_training_courses_score_a_candidate_by_its_mean_over_them():
    rc = _waypoints(duration_s=0.5)
    rc = dataclasses.replace(rc, task=dataclasses.replace(rc.task, training_courses=3,
                                                          course_seed=2),
                             optimize=dataclasses.replace(rc.optimize, compiled=True))
    points = rc.task.training_points()
    np.testing.assert_array_equal(points, course.draws(2, 3, len(COURSE)))
    weights = np.random.default_rng(9).normal(0, 0.3, (2, rc.controller.nweight))
    from papilio.experiments import evaluation
    scored = evaluation.evaluate_chunk(config.dumps(rc), weights, "waypoints", 1)
    expected = []
    for row in weights:
        each = []
        for flown in points:
            single = dataclasses.replace(rc, task=dataclasses.replace(
                rc.task, training_courses=0, targets_m=tuple(map(tuple, flown))))
            each.append(evaluation.evaluate_chunk(config.dumps(single), row[None], "waypoints",
                                                  1).fitness[0])
        expected.append(np.mean(each))
    np.testing.assert_allclose(scored.fitness, expected, atol=1e-12)


def test_training_starts_score_a_candidate_by_its_mean_from_each_start_on_both_paths():
    rc = config.from_dict({"preset": "swallowtail", "flight": {"duration_s": 0.3},
                           "task": {"name": "cruise", "training_starts": 3, "start_seed": 4,
                                    "start_spread_m_s": 0.2},
                           "optimize": {"compiled": True}})
    velocities = rc.task.training_velocities(rc.flight)
    assert velocities.shape == (3, 3) and np.all(velocities[:, 1] == 0)
    offsets = velocities - rc.flight.initial_velocity_m_s  # the swallowtail starts at 1.5 m/s
    assert np.abs(offsets).max() <= 0.2 and np.ptp(offsets[:, 0]) > 0.01
    np.testing.assert_array_equal(velocities, rc.task.training_velocities(rc.flight))
    weights = np.random.default_rng(3).normal(0, 0.3, (2, rc.controller.nweight))
    from papilio.experiments import evaluation
    scored = evaluation.evaluate_chunk(config.dumps(rc), weights, "cruise", 1)
    python = dataclasses.replace(rc, optimize=dataclasses.replace(rc.optimize, compiled=False))
    np.testing.assert_allclose(evaluation.evaluate_chunk(config.dumps(python), weights,
                                                         "cruise", 1).fitness,
                               scored.fitness, rtol=1e-9)
    expected = []
    for row in weights:
        each = []
        for velocity in velocities:
            single = dataclasses.replace(
                rc, task=dataclasses.replace(rc.task, training_starts=0),
                flight=dataclasses.replace(rc.flight, initial_velocity_m_s=tuple(velocity)))
            each.append(evaluation.evaluate_chunk(config.dumps(single), row[None], "cruise",
                                                  1).fitness[0])
        assert np.ptp(each) > 0  # the starts differ
        expected.append(np.mean(each))
    np.testing.assert_allclose(scored.fitness, expected, atol=1e-12)


def test_training_courses_from_training_starts_fly_every_pair():
    rc = _waypoints(duration_s=0.2)
    rc = dataclasses.replace(rc, task=dataclasses.replace(rc.task, training_courses=2,
                                                          training_starts=3))
    points, velocities = rc.task.training_conditions(rc.flight)
    assert points.shape == (6, len(COURSE), 3) and velocities.shape == (6, 3)
    pairs = {(p.tobytes(), v.tobytes()) for p, v in zip(points, velocities)}
    assert len(pairs) == 6
    with pytest.raises(config.ConfigError, match=r"task.start_spread_m_s must be a number"
                                                 r" in \(0, 1000\]"):
        config.from_dict({"task": {"name": "cruise", "start_spread_m_s": -0.1}})
    with pytest.raises(config.ConfigError, match="task.training_starts must be an integer"):
        config.from_dict({"task": {"name": "cruise", "training_starts": -1}})


def test_random_courses_keep_their_legs_turns_and_climbs():
    drawn = course.draws(seed=0, count=200, points=4)
    steps = np.diff(np.concatenate([np.zeros((200, 1, 3)), drawn], axis=1), axis=1)
    flat = np.linalg.norm(steps[..., :2], axis=2)
    assert flat.min() >= course.LEG_M[0] and flat.max() <= course.LEG_M[1]
    assert np.abs(steps[..., 2]).max() <= course.CLIMB_M
    heading = np.unwrap(np.arctan2(steps[..., 1], steps[..., 0]), axis=1)
    turns = np.degrees(np.abs(np.diff(heading, axis=1)))
    assert turns.max() <= course.TURN_DEG + 1e-9 and turns.max() > 80
    np.testing.assert_array_equal(course.draws(seed=0, count=200, points=4), drawn)


@pytest.mark.parametrize("shape", [course.CourseShape(), course.WIDE])
def test_a_course_shape_bounds_the_legs_turns_and_climbs_it_draws(shape):
    drawn = course.draws(seed=3, count=300, points=5, shape=shape)
    steps = np.diff(np.concatenate([np.zeros((300, 1, 3)), drawn], axis=1), axis=1)
    flat = np.linalg.norm(steps[..., :2], axis=2)
    assert flat.min() >= shape.leg_m[0] and flat.max() <= shape.leg_m[1]
    assert np.abs(steps[..., 2]).max() <= shape.climb_m
    unit = steps[..., :2] / flat[..., None]
    turns = np.degrees(np.arccos(np.clip(np.sum(unit[:, 1:] * unit[:, :-1], axis=2), -1, 1)))
    assert turns.max() <= shape.turn_deg + 1e-6 and turns.max() > 0.9 * shape.turn_deg
    assert np.abs(steps[..., 2]).max() > 0.9 * shape.climb_m
    assert flat.max() - flat.min() > 0.9 * (shape.leg_m[1] - shape.leg_m[0])


def test_the_default_course_shape_draws_the_courses_of_before():
    """Runs trained on task.training_courses before the course_* keys keep their courses."""
    run = config.from_dict({"task": {"name": "waypoints", "targets_m": [[0.5, 0, 0]] * 4,
                                     "training_courses": 8}})
    assert run.task.course_shape == course.CourseShape((0.4, 0.6), 90.0, 0.05)
    rng = np.random.default_rng(0)
    by_hand = []
    for _ in range(8):  # the drawing as it was written before the shape existed
        heading, position, points = 0.0, np.zeros(3), []
        for i in range(4):
            if i:
                heading += math.radians(rng.uniform(-90.0, 90.0))
            leg = rng.uniform(0.4, 0.6)
            position = position + [leg * math.cos(heading), leg * math.sin(heading),
                                   rng.uniform(-0.05, 0.05)]
            points.append(position)
        by_hand.append(points)
    np.testing.assert_array_equal(run.task.training_points(), np.array(by_hand))


def test_the_course_keys_draw_the_training_courses_and_are_checked():
    wide = {"name": "waypoints", "targets_m": [[0.5, 0, 0]] * 4, "training_courses": 4,
            "course_leg_m": [0.3, 1.5], "course_turn_deg": 180.0, "course_climb_m": 0.5}
    run = config.from_dict({"task": wide})
    assert run.task.course_shape == course.WIDE
    np.testing.assert_array_equal(run.task.training_points(),
                                  course.draws(0, 4, 4, course.WIDE))
    for key, value, message in [
            ("course_leg_m", [1.0, 0.5], "task.course_leg_m must be .low, high. with low <= high"),
            ("course_leg_m", [0.0, 0.5], "task.course_leg_m"),
            ("course_turn_deg", 181.0, "task.course_turn_deg must be a number in .0, 180."),
            ("course_climb_m", -0.1, "task.course_climb_m")]:
        with pytest.raises(config.ConfigError, match=message):
            config.from_dict({"task": dict(wide, **{key: value})})


def test_the_waypoints_env_draws_its_episodes_courses_with_the_configs_shape():
    from papilio import env as papilio_env
    run = papilio_env.run_config_for("waypoints")
    run = dataclasses.replace(run, task=dataclasses.replace(
        run.task, course_leg_m=(1.2, 1.5), course_turn_deg=180.0, course_climb_m=0.5))
    env = papilio_env.ButterflyVectorEnv(4, "waypoints", run_config=run)
    env.reset(seed=0)
    points = env._points()  # the courses the episodes fly, (4, K, 3)
    env.close()
    steps = np.diff(np.concatenate([np.zeros((4, 1, 3)), points], axis=1), axis=1)
    legs = np.linalg.norm(steps[..., :2], axis=2)
    assert legs.min() >= 1.2 and legs.max() <= 1.5
    assert np.abs(steps[..., 2]).max() > 0.05  # beyond the default shape's climbs


def test_a_course_passed_before_a_failure_in_the_same_chunk_counts_on_both_paths():
    """Flapping only (one 1 s chunk on the Python path), the body over 1.6 m/s at
    0.024 s (a numerical end), the point passed at 0.0034 s, before it: both
    paths end the flight there, complete."""
    rc = config.from_dict({"preset": "swallowtail",
                           "flight": {"duration_s": 0.5, "divergence_speed_m_s": 1.6}})
    butterfly, curve = factory.build(rc)
    free = Flights(butterfly, curve, rc.flight, nthread=1).run(1)
    assert free.terminated == [NUMERICAL] and free.steps[0] > 200
    rc = tasks.apply(rc, "waypoints", ((0.105, 0.0, 0.0),))
    flights = factory.flights_of(rc, butterfly, curve)
    python = flights.run(1, sink=DISCARD)
    compiled = drive.CompiledFlights(flights, fitness_name="waypoints").run(n=1)
    assert python.terminated == compiled.terminated == [COMPLETE]
    assert python.steps.tolist() == compiled.steps.tolist() == [41]
