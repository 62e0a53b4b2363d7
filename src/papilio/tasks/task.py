"""A task in one place: what its controller observes, its fitness, its per-step
reward, what ends its episodes and how they start.

``Task`` is the common base; ``CruiseTask``, ``GustTask`` (cruise through a
gust), ``WaypointsTask`` and ``FollowTask`` (a moving target) are the tasks of
papilio.tasks.registry.TASKS. A
task holds no state. Its per-step reward (progress(), reward_terms(), combine())
takes a ``Snapshot`` of flights and the progress of the step before: the Python
twin of what papilio.drive computes for the env at each control period's end
(csrc/drive/reward.c), held to it by tests/test_env_twin.py.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from papilio.control import signals
from papilio.flight import course as course_
from papilio.flight.params import ALTITUDE, COMPLETE, NUMERICAL, TIME, FlightParams
from papilio.physics import wind
from papilio.tasks import fitness

if TYPE_CHECKING:
    from papilio.tasks.registry import TaskParams

BODY_INPUTS = ("pitch", "roll", "altitude", "forward_velocity", "vertical_velocity",
               "pitch_rate", "roll_rate", "yaw_rate", "flap_state")
"""The body's state, as the waypoints and gust tasks' mlps see it."""
TARGET_INPUTS = ("target_forward", "target_left", "target_up", "target_distance")
"""The next point of a course in the body frame (a unit vector) and its distance."""
PER_SIDE_OUTPUTS = ("feathering_left", "feathering_right", "flap_offset_left",
                    "flap_offset_right", "flap_amplitude_left", "flap_amplitude_right")
"""Each wing's own feathering, flapping offset and amplitude."""


@dataclasses.dataclass(frozen=True)
class Start:
    """How flights or episodes start; None: as the run's config says."""

    velocity_m_s: np.ndarray | None = None
    """(n, 3) each one's initial velocity of the body, world frame, m/s; None:
    flight.initial_velocity_m_s."""
    points_m: np.ndarray | None = None
    """(n, K, 3) each one's course, m; None: the task's targets_m (or no course)."""


@dataclasses.dataclass(frozen=True)
class Snapshot:
    """n flights at the end of a control period, as a task's reward reads them:
    (n,) arrays unless said. The course's fields are None without a course."""

    forward_m_s: np.ndarray
    """Their centres of mass's forward (x) velocity, m/s."""
    score_sum: np.ndarray
    """The fitness's per-step terms summed so far (cruise: the time counted level, s)."""
    passed: np.ndarray | None = None
    """Points of the course passed (the index of the next one)."""
    distance_m: np.ndarray | None = None
    """The distance from the centre of mass to the next point (the last, once all are
    passed), m."""
    legs_m: np.ndarray | None = None
    """(n, K) the length of each leg of their courses, m."""
    last_reached_s: np.ndarray | None = None
    """When the course's last point was passed, s (NaN: not yet)."""


@dataclasses.dataclass(frozen=True)
class Task:
    """What a flight is for: the base of the tasks."""

    name: str
    description: str
    fitness: str
    """Its fitness (papilio.tasks.fitness.FITNESSES)."""
    inputs: tuple[str, ...]
    """Its mlp's inputs (papilio.control.signals.INPUTS): what the controller observes."""
    outputs: tuple[str, ...]
    """Its mlp's outputs (papilio.control.signals.OUTPUTS)."""
    course: ClassVar[bool] = False
    """Whether it flies a course (task.targets_m, or a moving target's path)."""
    moving: ClassVar[bool] = False
    """Whether its course is one moving target (papilio.flight.course.Course.moving)."""
    gust: ClassVar[bool] = False
    """Whether it needs a gust ([gust])."""
    ends: ClassVar[frozenset[str]] = frozenset({ALTITUDE, NUMERICAL})
    """Why a flight ends its episode before the flight time (papilio.flight.params'
    reasons): leaving the altitude band, a numerical failure."""
    success: ClassVar[str] = TIME
    """The end of a successful episode (papilio.flight.params' reasons): the
    flight time reached without leaving the band."""
    reward_names: ClassVar[tuple[str, ...]] = ("progress",)
    """reward_terms()'s names, in order (the drive's REWARD slot holds them so)."""

    def make_fitness(self, flight: FlightParams, cruise: fitness.CruiseParams, mass_kg: float,
                     course: course_.Course | None = None
                     ) -> fitness.Eq5 | fitness.Cruise | fitness.Waypoints | fitness.Follow:
        """Its fitness for flights run with flight's parameters (papilio.tasks.fitness.make)."""
        return fitness.make(self.fitness, flight, cruise, mass_kg, course=course)

    def terminates(self, reason: str) -> bool:
        """Whether a flight that ended for reason (papilio.flight.params: TIME,
        ALTITUDE, ...) ends its episode (terminated, not truncated at its time)."""
        return reason in self.ends

    def episode_start(self, rng: np.random.Generator, count: int, points: int = 0,
                      fixed_m: np.ndarray | None = None, flight: FlightParams | None = None,
                      spread_m_s: float = 0.0, shape: course_.CourseShape = course_.CourseShape()
                      ) -> Start:
        """How count episodes start now: from the flight's own start, the body's
        initial velocity offset at random within spread_m_s where flight is given
        (start_velocities); otherwise as the flight's. (points, fixed_m and shape: the
        course of a task that flies one.)"""
        return Start(velocity_m_s=self._velocities(rng, count, flight, spread_m_s))

    @staticmethod
    def _velocities(rng: np.random.Generator, count: int, flight: FlightParams | None,
                    spread_m_s: float) -> np.ndarray | None:
        if flight is None or not spread_m_s:
            return None
        return start_velocities(rng, count, flight, spread_m_s)

    def training_courses(self, params: "TaskParams") -> np.ndarray | None:
        """(N, K, 3) the random courses an optimisation scores candidates on, m;
        None: the task's own (or none)."""
        return None

    def training_start(self, params: "TaskParams", flight: FlightParams) -> Start:
        """The N starts an optimisation scores each candidate from (training_start())."""
        return training_start(params, flight, self.training_courses(params))

    def progress(self, now: Snapshot) -> np.ndarray:
        """(n,) what a step's reward counts the gain of (the base: the fitness's
        per-step terms summed)."""
        return now.score_sum

    def reward_terms(self, score: fitness.Eq5 | fitness.Cruise | fitness.Waypoints,
                     before: np.ndarray, after: np.ndarray, now: Snapshot
                     ) -> dict[str, np.ndarray]:
        """The terms, (n,) each, of the reward of a step that took progress() from
        before to after, now the flights at its end; score: the task's fitness
        (make_fitness()). The base: progress, the gain."""
        return {"progress": after - before}

    def combine(self, terms: dict[str, np.ndarray]) -> np.ndarray:
        """(n,) a step's reward from its reward_terms() (the base: their sum)."""
        return sum(terms.values())

    def step_reward(self, score: fitness.Eq5 | fitness.Cruise | fitness.Waypoints,
                    before: np.ndarray, after: np.ndarray, now: Snapshot) -> np.ndarray:
        """(n,) the reward of a step (reward_terms(), combined)."""
        return self.combine(self.reward_terms(score, before, after, now))


@dataclasses.dataclass(frozen=True)
class CruiseTask(Task):
    """Level flight at a target speed: the cruise fitness; a step's reward is its
    time within the altitude tolerance over the flight time, times the speed factor
    at its forward speed (an episode's rewards sum to about level fraction x
    speed factor)."""

    name: str = "cruise"
    description: str = "level flight at a target speed"
    fitness: str = "cruise"
    inputs: tuple[str, ...] = signals.DEFAULT_INPUTS
    outputs: tuple[str, ...] = signals.SHARED_OUTPUTS
    reward_names: ClassVar[tuple[str, ...]] = ("level", "speed_factor")

    def reward_terms(self, score: fitness.Cruise, before: np.ndarray, after: np.ndarray,
                     now: Snapshot) -> dict[str, np.ndarray]:
        """level, (level time of the step, s) / T_run; speed_factor,
        score.speed_factor(forward speed at its end, m/s)."""
        return {"level": (after - before) / score.duration_s,
                "speed_factor": score.speed_factor(now.forward_m_s)}

    def combine(self, terms: dict[str, np.ndarray]) -> np.ndarray:
        """(n,) level x speed_factor."""
        return terms["level"] * terms["speed_factor"]


@dataclasses.dataclass(frozen=True)
class GustTask(CruiseTask):
    """Hold course and altitude through a gust: the cruise fitness, a step counting
    as level only within cruise.course_tolerance_m of the straight course too."""

    name: str = "gust"
    description: str = "hold course and altitude through a gust"
    inputs: tuple[str, ...] = BODY_INPUTS
    outputs: tuple[str, ...] = PER_SIDE_OUTPUTS
    gust: ClassVar[bool] = True
    default_gust: ClassVar[wind.GustParams] = wind.GustParams(
        kind="1-cos", start_s=1.0, duration_s=0.5, velocity_m_s=(0.0, 0.5, 0.0))
    """Its gust where the config gives none: a side gust of 0.5 m/s at its peak
    from the right (blowing to +y, the butterfly's left), 1 s into the flight, for
    0.5 s. Assumption: the gust target's 0.5 m/s."""
    default_course_tolerance_m: ClassVar[float] = 0.1
    """Its course tolerance where the config gives none, m: a waypoint's radius."""


@dataclasses.dataclass(frozen=True)
class WaypointsTask(Task):
    """Pass a course of 3-D points in order, each within a radius: the waypoints
    fitness; a step's reward is its gain in progress k + (1 - d / l), plus the
    finishing bonus (T_run - t_K) / T_run on the last point (an episode that
    passes every point sums to its H)."""

    name: str = "waypoints"
    description: str = "pass 3-D points in order, each within a radius"
    fitness: str = "waypoints"
    inputs: tuple[str, ...] = BODY_INPUTS + TARGET_INPUTS
    outputs: tuple[str, ...] = PER_SIDE_OUTPUTS
    course: ClassVar[bool] = True
    ends: ClassVar[frozenset[str]] = frozenset({ALTITUDE, NUMERICAL, COMPLETE})
    """Leaving the altitude band, a numerical failure, or passing the last point."""
    success: ClassVar[str] = COMPLETE
    """The last point passed."""
    reward_names: ClassVar[tuple[str, ...]] = ("progress", "finishing_bonus")

    def episode_start(self, rng: np.random.Generator, count: int, points: int = 0,
                      fixed_m: np.ndarray | None = None, flight: FlightParams | None = None,
                      spread_m_s: float = 0.0, shape: course_.CourseShape = course_.CourseShape()
                      ) -> Start:
        """count episodes each on fixed_m ((K, 3), m) or else a random course of
        points points drawn as shape says (papilio.flight.course.draw), drawn first, and
        from the flight's start as Task.episode_start."""
        points_m = np.stack([fixed_m if fixed_m is not None
                             else course_.draw(rng, points, shape) for _ in range(count)])
        return Start(velocity_m_s=self._velocities(rng, count, flight, spread_m_s),
                     points_m=points_m)

    def training_courses(self, params: "TaskParams") -> np.ndarray | None:
        """(params.training_courses, K, 3) random courses of as many points as
        params.targets_m (papilio.flight.course.draws, seed params.course_seed), m;
        None where training_courses is 0."""
        if not params.training_courses:
            return None
        return course_.draws(params.course_seed, params.training_courses, len(params.targets_m),
                             params.course_shape)

    def progress(self, now: Snapshot) -> np.ndarray:
        """(n,) k + (1 - d / l) (papilio.tasks.fitness.course_progress), d the
        present distance to the next point, m."""
        count = now.legs_m.shape[1]
        leg = now.legs_m[np.arange(len(now.passed)), np.minimum(now.passed, count - 1)]
        return fitness.course_progress(now.passed, now.distance_m, leg, count)

    def reward_terms(self, score: fitness.Waypoints, before: np.ndarray, after: np.ndarray,
                     now: Snapshot) -> dict[str, np.ndarray]:
        """progress, after - before; finishing_bonus, papilio.tasks.fitness's once
        the last point is passed (0 before); the reward is their sum."""
        return {"progress": after - before, "finishing_bonus": fitness.finishing_bonus(
            now.passed, now.last_reached_s, now.legs_m.shape[1], score.duration_s)}


@dataclasses.dataclass(frozen=True)
class FollowTask(Task):
    """Follow a moving target (a seeded path, papilio.flight.course.draw_path):
    the follow fitness; a step's reward is its closeness dt / (1 + (d / r)^2) over
    the flight time (an episode's rewards sum to its H). Losing the target does
    not end a flight: far from it a step's closeness tends to 0, so a flight that
    loses it scores little for the rest of its time, and one that ended early
    would score the same nothing; the flight ends when it leaves the altitude
    band, or on a numerical failure."""

    name: str = "follow"
    description: str = "follow a moving target"
    fitness: str = "follow"
    inputs: tuple[str, ...] = BODY_INPUTS + TARGET_INPUTS
    outputs: tuple[str, ...] = PER_SIDE_OUTPUTS
    course: ClassVar[bool] = True
    moving: ClassVar[bool] = True
    reward_names: ClassVar[tuple[str, ...]] = ("closeness",)

    def episode_start(self, rng: np.random.Generator, count: int, points: int = 0,
                      fixed_m: np.ndarray | None = None, flight: FlightParams | None = None,
                      spread_m_s: float = 0.0,
                      shape: course_.PathShape = course_.PathShape()) -> Start:
        """count episodes each on fixed_m ((P, 3), m, a path) or else a random path
        drawn as shape says (papilio.flight.course.draw_path), drawn first, and from
        the flight's start as Task.episode_start."""
        points_m = np.stack([fixed_m if fixed_m is not None else course_.draw_path(rng, shape)
                             for _ in range(count)])
        return Start(velocity_m_s=self._velocities(rng, count, flight, spread_m_s),
                     points_m=points_m)

    def training_courses(self, params: "TaskParams") -> np.ndarray | None:
        """(params.training_courses, P, 3) random paths (papilio.flight.course.draw_paths,
        seed params.course_seed), m; None where training_courses is 0."""
        if not params.training_courses:
            return None
        return course_.draw_paths(params.course_seed, params.training_courses,
                                  params.path_shape)

    def reward_terms(self, score: fitness.Follow, before: np.ndarray, after: np.ndarray,
                     now: Snapshot) -> dict[str, np.ndarray]:
        """closeness, the step's closeness summed (s) over T_run."""
        return {"closeness": (after - before) / score.duration_s}


def start_velocities(rng: np.random.Generator, count: int, flight: FlightParams,
                     spread_m_s: float) -> np.ndarray:
    """(count, 3) flight.initial_velocity_m_s plus random offsets along x (forward)
    and z (up), uniform within +/- spread_m_s, drawn from rng, m/s."""
    offsets = rng.uniform(-spread_m_s, spread_m_s, (count, 2))
    velocities = np.repeat(np.array(flight.initial_velocity_m_s, dtype=float)[None], count,
                           axis=0)
    velocities[:, [0, 2]] += offsets
    return velocities


def training_velocities(params: "TaskParams", flight: FlightParams) -> np.ndarray | None:
    """(params.training_starts, 3) start_velocities within params.start_spread_m_s
    (seed params.start_seed), m/s; None where training_starts is 0."""
    if not params.training_starts:
        return None
    return start_velocities(np.random.default_rng(params.start_seed), params.training_starts,
                            flight, params.start_spread_m_s)


def training_start(params: "TaskParams", flight: FlightParams,
                   courses: np.ndarray | None = None) -> Start:
    """The N starts an optimisation scores each candidate from: every course of
    courses ((C, K, 3), m) from every training velocity, or either alone;
    Start() for the run's own course and start."""
    velocities = training_velocities(params, flight)
    if courses is not None and velocities is not None:
        return Start(np.tile(velocities, (len(courses), 1)),
                     np.repeat(courses, len(velocities), axis=0))
    return Start(velocities, courses)
