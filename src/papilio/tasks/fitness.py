"""Fitnesses H maximised by the optimisers: Ooe et al.'s eq. 5, and cruise.

Eq. 5 (``literal``, ``corrected``):

    H = sum over steps t of h(t),   h = x             if |y| <= 0.05 m
                                     h = |1 - y| x     if |y| <= 0.5 m

x: forward distance travelled from the start at step t, m; y: altitude
relative to the start, m. A flight ends when |y| > 0.5 m; a numerical failure
scores minus infinity. Read literally, |1 - y| exceeds 1 for y < 0, so sinking
up to 0.5 m scores more than level flight; the ``corrected`` variant uses
(1 - |y|) x, the likely intent. H is kept on the paper's scale, one term per
paper step of 1/1.2e-4 s, whatever dt the run uses: each step's term is
weighted by dt / (1/1.2e-4 s).

Cruise (``cruise``, Cruise): level flight at a target speed for little power,

    H = (T_level / T_run) / (1 + ((u - u_target) / u_tol)^2) / (1 + p / p_scale)

T_level: time the flight spends within the altitude tolerance of its start, s;
T_run: the configured flight time, s; u: mean forward speed, the final x over
the time flown, m/s; p: mean positive mechanical power of the wing servos per
kg of the butterfly's mass, W/kg. H is in [0, 1], deterministic; a numerical
failure scores minus infinity, and the flight still ends only at |y| > 0.5 m.
With a course tolerance, a step counts as level only if the flight is also
within that distance of its straight course (|lateral| <= tol), the gust task's
"hold course and altitude".

Waypoints (``waypoints``, Waypoints): a course of K points passed in order
(papilio.flight.course),

    H = k + (1 - d / l, within [0, 1]) for k < K,   H = K + (T_run - t_K) / T_run for k = K

k: points passed; d: the closest approach to the next point, l: the length of
the leg to it (from the point before, or the start); t_K: when the last point
was passed, s. H is in [0, K + 1]: each point counts one, getting closer to the
next counts up to one more, and finishing sooner a fraction more. Its two terms
are course_progress() and finishing_bonus(), which the env's reward uses too
(papilio.tasks.task), as it uses Cruise.speed_factor().

Follow (``follow``, Follow): one moving target (papilio.flight.course, a
course with interval_s),

    H = (1 / T_run) sum over steps of dt / (1 + (d / r)^2)

d: the distance from the centre of mass to the target after the step, m; r:
the course's radius_m, the distance at which a step counts half. H is in
[0, 1]: 1 for a flight that sits on the target for the whole flight time; a
flight that ends early (out of the band) scores nothing for the rest.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np

from papilio import parameters
from papilio.flight import course as course_
from papilio.flight.params import NUMERICAL, FlightParams
from papilio.flight.record import FlightRecord
from papilio.parameters import param

PAPER_DT_S = 1e-4 / 1.2
"""The paper's time step, s: the unit of H's sum."""
VARIANTS = ("literal", "corrected")
FITNESSES = (*VARIANTS, "cruise", "waypoints", "follow")
"""Every fitness by name (config ``optimize.fitness``)."""


class FitnessError(ValueError):
    """An unknown fitness or a bad cruise parameter; the message names it."""


@dataclasses.dataclass(frozen=True)
class Eq5:
    """Per-step terms of H (a papilio.flight.params.StepScore)."""

    needs_power: ClassVar[bool] = False
    """Eq. 5 needs no servo work (Flights.run(power=False))."""
    variant: str = "literal"
    """'literal' (as printed, the default when reproducing) or 'corrected'."""
    dt_s: float = PAPER_DT_S
    """The run's time step, s."""
    level_band_m: float = 0.05
    """|y| up to which h = x, m. Source: Ooe et al."""
    altitude_limit_m: float = 0.5
    """|y| beyond which a flight ends (and scores no more), m. Source: Ooe et al."""

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise FitnessError(f"unknown fitness {self.variant!r}; choose one of:"
                               f" {', '.join(VARIANTS)}")

    @classmethod
    def of_flight(cls, params: FlightParams, variant: str) -> "Eq5":
        """Eq. 5 for flights run with params (their dt and altitude band)."""
        return cls(variant, params.dt_s, altitude_limit_m=params.altitude_limit_m)

    def __call__(self, forward_m: np.ndarray, altitude_m: np.ndarray) -> np.ndarray:
        x, y = forward_m, altitude_m
        if self.variant == "literal":
            factor = np.abs(1.0 - y)
        else:
            factor = 1.0 - np.abs(y)
        h = np.where(np.abs(y) <= self.level_band_m, x, factor * x)
        h = np.where(np.abs(y) <= self.altitude_limit_m, h, 0.0)
        return h * (self.dt_s / PAPER_DT_S)

    def flight_fitness(self, record: FlightRecord) -> np.ndarray:
        """(n,) H of each flight of a record run with this score; -inf on failure."""
        return flight_fitness(record)


def flight_fitness(record: FlightRecord, h: np.ndarray | None = None) -> np.ndarray:
    """(n,) H of each flight, -inf where it failed numerically: h, or by default
    the record's score (the H of a record run with an Eq5 score)."""
    failed = np.array([t == NUMERICAL for t in record.terminated])
    return np.where(failed, -np.inf, record.score if h is None else h)


@dataclasses.dataclass(frozen=True)
class CruiseParams:
    """The cruise fitness's targets (config section ``[cruise]``)."""

    SECTION: ClassVar[str] = "cruise"
    """Its config section."""

    target_speed_m_s: float = param(
        1.5, unit="m/s", bounds="(0, 100)", plugin="target_speed",
        source="Assumption: inside the 1-3 m/s of butterflies' cruise (Dudley 1990: above 1 m/s"
               " in an insectary)",
        doc="Forward speed to fly at.")
    altitude_tolerance_m: float = param(
        0.05, unit="m", bounds="(0, 1e4]", plugin="altitude_tolerance",
        source="the level band of Ooe et al.'s eq. 5",
        doc="|altitude - start| up to which a step counts as level.")
    speed_tolerance_m_s: float = param(0.5, unit="m/s", bounds="(0, 1e3]", source="Assumption",
                                       plugin="speed_tolerance",
                                       doc="Speed error at which the speed factor is 1/2.")
    power_scale_w_kg: float = param(
        20.0, unit="W/kg", bounds="(0, 1e6]",
        source="about Dudley 1991's 20.2 W/kg for butterflies with no elastic storage (12.5 W/kg"
               " with perfect)",
        doc="Mean positive servo power per kg at which the power factor is 1/2 (the power's"
            " weight: lower weighs it more).")
    course_tolerance_m: float = param(
        0.0, unit="m", bounds="[0, 1e4]", plugin="course_tolerance",
        source="Assumption: the gust task's 0.1 m, the radius of a waypoint",
        doc="|y - start|, the distance from the straight course along x, up to which a step"
            " counts as level too; 0: not checked (the cruise task's).")

    def validate(self) -> None:
        parameters.check(self, self.SECTION, FitnessError)


@dataclasses.dataclass(frozen=True)
class Cruise:
    """The cruise fitness (module docstring): per-step time within the altitude
    tolerance (a papilio.flight.params.StepScore, summed into record.score), combined with
    the flight's speed and servo work by flight_fitness()."""

    needs_power: ClassVar[bool] = True
    """Cruise needs the servos' work (Flights.run(power=True))."""
    params: CruiseParams
    duration_s: float
    """The configured flight time T_run, s."""
    dt_s: float
    """The run's time step, s."""
    mass_kg: float
    """The butterfly's mass, kg (the power is per kg of it)."""

    def __post_init__(self):
        self.params.validate()

    @property
    def needs_lateral(self) -> bool:
        """Whether the per-step terms need the flight's distance from its course."""
        return self.params.course_tolerance_m > 0

    def __call__(self, forward_m: np.ndarray, altitude_m: np.ndarray,
                 lateral_m: np.ndarray | None = None) -> np.ndarray:
        """(m, k) seconds of each step spent within the altitude tolerance (and,
        with a course tolerance, within it of the course: lateral_m, (m, k))."""
        level = np.abs(altitude_m) <= self.params.altitude_tolerance_m
        if self.needs_lateral:
            level &= np.abs(lateral_m) <= self.params.course_tolerance_m
        return np.where(level, self.dt_s, 0.0)

    def speed_factor(self, speed_m_s: np.ndarray) -> np.ndarray:
        """1 / (1 + ((u - u_target) / u_tol)^2) at forward speeds u = speed_m_s, m/s;
        in (0, 1], 1 at the target speed."""
        p = self.params
        return 1.0 / (1.0 + ((speed_m_s - p.target_speed_m_s) / p.speed_tolerance_m_s) ** 2)

    def factors(self, record: FlightRecord) -> dict[str, np.ndarray]:
        """The terms of H for each flight, (n,) each: level_time_s, level_fraction,
        mean_forward_speed_m_s, speed_factor, mean_positive_power_w_kg,
        mean_net_power_w_kg, power_factor."""
        if record.positive_work_j is None:
            raise FitnessError("the cruise fitness needs the servos' work: run the flights"
                               " with power=True")
        p = self.params
        flown = record.sim_time_s
        with np.errstate(invalid="ignore", divide="ignore"):
            speed = np.where(flown > 0, record.final_com_m[:, 0] / flown, 0.0)
            per_kg = np.where(flown > 0, 1.0 / (self.mass_kg * flown), 0.0)
        positive, net = record.positive_work_j * per_kg, record.net_work_j * per_kg
        return {
            "level_time_s": record.score,
            "level_fraction": record.score / self.duration_s,
            "mean_forward_speed_m_s": speed,
            "speed_factor": self.speed_factor(speed),
            "mean_positive_power_w_kg": positive,
            "mean_net_power_w_kg": net,
            "power_factor": 1.0 / (1.0 + positive / p.power_scale_w_kg),
        }

    def figures(self, record: FlightRecord, flight: int = 0) -> dict[str, float]:
        """factors() of one flight, JSON-ready."""
        return {name: float(value[flight]) for name, value in self.factors(record).items()}

    def flight_fitness(self, record: FlightRecord) -> np.ndarray:
        """(n,) H of each flight of a record run with this score and power=True;
        -inf on failure."""
        terms = self.factors(record)
        return flight_fitness(record, terms["level_fraction"] * terms["speed_factor"]
                              * terms["power_factor"])


@dataclasses.dataclass(frozen=True)
class Waypoints:
    """The waypoints fitness (module docstring), from a record's course progress."""

    needs_power: ClassVar[bool] = False
    needs_lateral: ClassVar[bool] = False
    course: course_.Course
    duration_s: float
    """The configured flight time T_run, s."""

    def __call__(self, forward_m: np.ndarray, altitude_m: np.ndarray,
                 lateral_m: np.ndarray | None = None) -> np.ndarray:
        """No per-step terms: H comes from the course's progress."""
        return np.zeros_like(forward_m)

    def factors(self, record: FlightRecord) -> dict[str, np.ndarray]:
        """passed (n,), closest_m (n,), reached_s (n, K) of each flight."""
        if record.course_reached_s is None:
            raise FitnessError("the waypoints fitness needs flights flown with a course")
        reached = record.course_reached_s
        return {"passed": np.isfinite(reached).sum(axis=1), "closest_m": record.course_closest_m,
                "reached_s": reached}

    def flight_fitness(self, record: FlightRecord) -> np.ndarray:
        """(n,) H of each flight; -inf on failure."""
        terms = self.factors(record)
        passed, count = terms["passed"], len(self.course.targets_m)
        if record.course_points_m is not None:  # each flight's own course
            legs = course_.legs(record.course_points_m)
        else:
            legs = np.broadcast_to(self.course.legs_m(), (len(passed), count))
        leg = legs[np.arange(len(passed)), np.minimum(passed, count - 1)]
        progress = course_progress(passed, terms["closest_m"], leg, count)
        return flight_fitness(record, progress + finishing_bonus(
            passed, terms["reached_s"][:, -1], count, self.duration_s))

    def figures(self, record: FlightRecord, flight: int = 0) -> dict:
        """factors() of one flight, JSON-ready (NaN reach times as None)."""
        terms = self.factors(record)
        return {"passed": int(terms["passed"][flight]),
                "points": len(self.course.targets_m),
                "closest_to_next_m": (None if not np.isfinite(terms["closest_m"][flight])
                                      else float(terms["closest_m"][flight])),
                "reached_s": [None if math.isnan(t) else float(t)
                              for t in terms["reached_s"][flight]]}


@dataclasses.dataclass(frozen=True)
class Follow:
    """The follow fitness (module docstring): per-step closeness to a moving
    target, summed into record.score (s), over the flight time."""

    needs_power: ClassVar[bool] = False
    needs_lateral: ClassVar[bool] = False
    needs_track: ClassVar[bool] = True
    """Its per-step terms need the track and the target (track_terms)."""
    course: course_.Course
    """The target's path (course.moving) and r, its radius_m."""
    duration_s: float
    """The configured flight time T_run, s."""
    dt_s: float
    """The run's time step, s."""

    def __call__(self, forward_m: np.ndarray, altitude_m: np.ndarray,
                 lateral_m: np.ndarray | None = None) -> np.ndarray:
        """No terms from the track's x and z alone: track_terms()."""
        return np.zeros_like(forward_m)

    def track_terms(self, track_m: np.ndarray, target_m: np.ndarray) -> np.ndarray:
        """(m, k) dt / (1 + (d / r)^2) of each step: the centre of mass track_m and
        the target target_m after it, (m, k, 3) relative to the start, m
        (papilio.drive's follow term, in the same operations)."""
        gap = track_m - target_m
        q = np.sqrt(gap[..., 0] * gap[..., 0] + gap[..., 1] * gap[..., 1]
                    + gap[..., 2] * gap[..., 2]) / self.course.radius_m
        return self.dt_s / (1.0 + q * q)

    def factors(self, record: FlightRecord) -> dict[str, np.ndarray]:
        """close_s (n,), the closeness summed over the flight, s; flown_s, the time flown."""
        return {"close_s": record.score, "flown_s": record.sim_time_s}

    def flight_fitness(self, record: FlightRecord) -> np.ndarray:
        """(n,) H of each flight; -inf on failure."""
        return flight_fitness(record, record.score / self.duration_s)

    def figures(self, record: FlightRecord, flight: int = 0) -> dict[str, float]:
        """factors() of one flight, JSON-ready."""
        return {name: float(value[flight]) for name, value in self.factors(record).items()}


def course_progress(passed: np.ndarray, distance_m: np.ndarray, leg_m: np.ndarray,
                    count: int) -> np.ndarray:
    """(n,) progress along courses of count points: k + (1 - d / l, within [0, 1])
    before the last point, count once it is passed. passed: k, the points passed
    (n,); distance_m: d, the distance to the next point, m (the closest approach
    for H, the present one for the env's reward); leg_m: l, the length of the leg
    to it, m."""
    with np.errstate(invalid="ignore"):
        closer = np.clip(1.0 - distance_m / leg_m, 0.0, 1.0)
    return passed + np.where(passed < count, closer, 0.0)


def finishing_bonus(passed: np.ndarray, last_s: np.ndarray, count: int,
                    duration_s: float) -> np.ndarray:
    """(n,) (T_run - t_K) / T_run where all count points are passed, else 0: last_s,
    t_K, when the last point was passed, s (NaN: not); duration_s, T_run, s."""
    return np.where(passed == count, (duration_s - last_s) / duration_s, 0.0)


def check(name: str) -> None:
    """Raise FitnessError unless name is one of FITNESSES."""
    if name not in FITNESSES:
        raise FitnessError(f"unknown fitness {name!r}; choose one of: {', '.join(FITNESSES)}")


def make(name: str, flight: FlightParams, cruise: CruiseParams,
         mass_kg: float, course: course_.Course | None = None
         ) -> Eq5 | Cruise | Waypoints | Follow:
    """The fitness called name for flights run with flight's parameters
    (cruise and mass_kg serve the cruise fitness, course the waypoints and follow ones)."""
    check(name)
    if name == "follow":
        if course is None or not course.moving:
            raise FitnessError("the follow fitness needs a moving target: the follow task")
        return Follow(course, flight.duration_s, flight.dt_s)
    if name == "waypoints":
        if course is None:
            raise FitnessError("the waypoints fitness needs a course: task.targets_m")
        return Waypoints(course, flight.duration_s)
    if name == "cruise":
        return Cruise(cruise, flight.duration_s, flight.dt_s, mass_kg)
    return Eq5.of_flight(flight, name)
