"""A course of waypoints: 3-D points to pass in order, each within a radius;
or one moving target, the points its path.

The points are relative to the butterfly's centre of mass at the start, in
the world frame (x forward, y left, z up), m. A flight passes a point when its
body's centre of mass comes within ``radius_m`` of it, and only once it has
passed the points before it. ``Progress`` keeps, per flight, the next point,
the time each point was passed and the closest approach to the next one; the
Python path (papilio.flight.flights) and papilio.drive walk a flight's steps
through it alike.

A course with ``interval_s`` > 0 is one moving target instead (the follow
task): at point i at time i interval_s, linearly in between (target_at), held
at the last point after it; no point is passed. ``PathShape`` and
``draw_path`` give the seeded paths of such a target: a flower swaying in the
wind while it drifts ahead ("sway"), or a point wandering ahead ("wander").
"""

from __future__ import annotations

import csv
import dataclasses
import math
import pathlib

import numpy as np

from papilio import files

MAX_TARGETS = 256
"""The most points a course may hold."""
MAX_FILE_BYTES = 1 << 20
"""Largest targets file, bytes (1 MiB)."""


class CourseError(ValueError):
    """A course or its file is invalid; the message names what and where."""


@dataclasses.dataclass(frozen=True)
class Course:
    """Waypoints to pass in order."""

    targets_m: tuple[tuple[float, float, float], ...] = ()
    """The points, relative to the start's centre of mass, world frame, m."""
    radius_m: float = 0.1
    """How close the centre of mass must come to a point to pass it, m (a moving
    target's: the distance at which the follow fitness's closeness is 1/2)."""
    interval_s: float = 0.0
    """0: points passed in order; > 0: one moving target at point i at time
    i interval_s, s."""

    @property
    def moving(self) -> bool:
        """Whether the points are one moving target's path."""
        return self.interval_s > 0

    def validate(self, key: str = "task") -> None:
        if not (1 <= len(self.targets_m) <= MAX_TARGETS):
            raise CourseError(f"{key}.targets_m must hold 1 to {MAX_TARGETS} points [x, y, z]"
                              f" (m), got {len(self.targets_m)}")
        for i, point in enumerate(self.targets_m):
            if len(point) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                          and math.isfinite(v) for v in point):
                raise CourseError(f"{key}.targets_m[{i}] must be 3 finite numbers [x, y, z]"
                                  f" (m), got {list(point)!r}")
        if not (isinstance(self.radius_m, (int, float)) and math.isfinite(self.radius_m)
                and self.radius_m > 0):
            raise CourseError(f"{key}.radius_m must be a number > 0 (m), got {self.radius_m!r}")
        if not (isinstance(self.interval_s, (int, float)) and math.isfinite(self.interval_s)
                and self.interval_s >= 0):
            raise CourseError(f"{key}.follow_interval_s must be a number >= 0 (s), got"
                              f" {self.interval_s!r}")

    @property
    def points(self) -> np.ndarray:
        """(K, 3) the targets, m."""
        return np.array(self.targets_m, dtype=float).reshape(-1, 3)

    def legs_m(self) -> np.ndarray:
        """(K,) the length of each leg: from the start (the origin) or the point
        before to each point, m."""
        return legs(self.points)


def legs(points: np.ndarray) -> np.ndarray:
    """(..., K) the leg lengths of courses (..., K, 3): from the start (the origin)
    or the point before to each point, m."""
    points = np.asarray(points, dtype=float)
    start = np.zeros((*points.shape[:-2], 1, 3))
    return np.linalg.norm(np.diff(np.concatenate([start, points], axis=-2), axis=-2), axis=-1)


def load(path: str | pathlib.Path) -> tuple[tuple[float, float, float], ...]:
    """The points of a targets file: CSV rows x, y, z in m (blank lines, '#'
    comments and a header row x, y, z before the first point are skipped). Raises
    CourseError naming the file and line of the first problem."""
    path = pathlib.Path(path)
    text = files.read_text(path, MAX_FILE_BYTES, "the targets file", CourseError)
    try:
        rows = list(csv.reader(text.splitlines()))
    except csv.Error as error:  # a NUL byte, a field over the csv module's limit
        raise CourseError(f"{path}: not a CSV of x, y, z rows: {error}") from None
    points = []
    for number, row in enumerate(rows, start=1):
        cells = [cell.strip() for cell in row]
        if not cells or not any(cells) or cells[0].startswith("#"):
            continue
        if not points and [cell.lower() for cell in cells] == ["x", "y", "z"]:
            continue
        if len(cells) != 3:
            raise CourseError(f"{path}:{number}: a point needs 3 numbers x, y, z (m), got"
                              f" {len(cells)}: {_shown_row(row)!r}")
        try:
            point = tuple(float(cell) for cell in cells)
        except ValueError:
            raise CourseError(f"{path}:{number}: x, y, z must be numbers (m), got"
                              f" {_shown_row(row)!r}") from None
        if not all(math.isfinite(v) for v in point):
            raise CourseError(f"{path}:{number}: the point {_shown_row(row)!r} is not finite")
        points.append(point)
    if not points:
        raise CourseError(f"{path} holds no points: give one x, y, z row (m) per waypoint")
    if len(points) > MAX_TARGETS:
        raise CourseError(f"{path} holds {len(points)} points; a course takes at most"
                          f" {MAX_TARGETS}")
    return tuple(points)


def _shown_row(row: list[str], most: int = 80) -> str:
    """A CSV row as a message shows it: at most `most` characters."""
    text = ",".join(row)
    return text if len(text) <= most else text[:most] + "..."


LEG_M = (0.4, 0.6)
"""Range of a random course's leg lengths, m. Assumption: a few body lengths more
than the 0.1 m radius, so a leg takes a few wingbeats."""
TURN_DEG = 90.0
"""A random course turns by up to this much, left or right, at each point, deg:
the 90 deg turn of a course target."""
CLIMB_M = 0.05
"""A random course's points rise or fall by up to this much from one to the next, m."""


@dataclasses.dataclass(frozen=True)
class CourseShape:
    """How a random course is drawn (papilio.tasks.registry.TaskParams' course_* keys)."""

    leg_m: tuple[float, float] = LEG_M
    """Range of its leg lengths, m."""
    turn_deg: float = TURN_DEG
    """Each leg turns by up to this much from the one before, left or right, deg."""
    climb_m: float = CLIMB_M
    """Each point rises or falls by up to this much from the one before, m."""


WIDE = CourseShape(leg_m=(0.3, 1.5), turn_deg=180.0, climb_m=0.5)
"""Courses an artist would draw: legs of 0.3-1.5 m, turns up to 180 deg, climbs and
descents up to 0.5 m a leg (a flower well above or below the start)."""


def draw(rng: np.random.Generator, points: int = 4, shape: CourseShape = CourseShape()
         ) -> np.ndarray:
    """(points, 3) a random course from the start, m: legs of shape.leg_m, each turning
    by up to shape.turn_deg from the one before (the first straight ahead, x), rising
    or falling by up to shape.climb_m."""
    heading, position, out = 0.0, np.zeros(3), []
    for i in range(points):
        if i:
            heading += math.radians(rng.uniform(-shape.turn_deg, shape.turn_deg))
        leg = rng.uniform(*shape.leg_m)
        position = position + [leg * math.cos(heading), leg * math.sin(heading),
                               rng.uniform(-shape.climb_m, shape.climb_m)]
        out.append(position)
    return np.array(out)


def draws(seed: int, count: int, points: int = 4, shape: CourseShape = CourseShape()
          ) -> np.ndarray:
    """(count, points, 3) count random courses drawn from seed, m."""
    rng = np.random.default_rng(seed)
    return np.stack([draw(rng, points, shape) for _ in range(count)])


def target_at(points: np.ndarray, interval_s: float, time_s: np.ndarray) -> np.ndarray:
    """(m, k, 3) where a moving target is at times time_s (m, k) on paths points
    (m, P, 3) sampled every interval_s: linearly between the points, the last one
    after it, m (papilio.drive's target_at, in the same operations)."""
    points, time = np.asarray(points, dtype=float), np.asarray(time_s, dtype=float)
    last = points.shape[1] - 1
    s = time / interval_s
    i = np.floor(s)
    inside = i < last
    index = np.where(inside, i, 0).astype(np.int64)
    rows = np.arange(len(points))[:, None]
    a, b = points[rows, index], points[rows, np.minimum(index + 1, last)]
    return np.where(inside[..., None], a + (b - a) * (s - i)[..., None], points[:, last][:, None])


class Progress:
    """Where n flights are on a course: the next point, when each was passed,
    and the closest approach to the next one (a moving target: where it is).

    points: (n, K, 3) a course of K points for each flight (m), instead of
    course's own (its radius serves all).
    """

    def __init__(self, n: int, course: Course, points: np.ndarray | None = None):
        self.course = course
        self.points = (np.broadcast_to(course.points, (n, *course.points.shape))
                       if points is None else np.asarray(points, dtype=float))
        self.next = np.zeros(n, dtype=np.int64)
        self.reached_s = np.full((n, self.points.shape[1]), np.nan)
        self.closest_m = np.full(n, np.inf)

    def target(self, flights: np.ndarray, time_s: float = 0.0) -> np.ndarray:
        """(m, 3) each flight's next point (the last one once all are passed; a
        moving target: where it is at time_s), m."""
        if self.course.moving:
            return self.track(flights, np.full((len(flights), 1), time_s))[:, 0]
        return self.points[flights, np.minimum(self.next[flights], self.points.shape[1] - 1)]

    def track(self, flights: np.ndarray, time_s: np.ndarray) -> np.ndarray:
        """(m, k, 3) where the flights' moving targets are at times time_s (m, k), m."""
        return target_at(self.points[flights], self.course.interval_s, time_s)

    def walk(self, flights: np.ndarray, com_m: np.ndarray, first_step: int, dt_s: float,
             limit: np.ndarray | None = None, commit: bool = True) -> np.ndarray:
        """Take the flights' centre of mass after each of k steps, (m, k, 3)
        relative to the start, the first of them ending at step first_step + 1;
        steps at or after limit (m,) (default k) do not count.

        Returns:
          (m,) for each flight, 1 + the step index within the chunk at which it
          passed its last point, or k + 1 if it did not (then or before).
          With commit False the progress is not kept (a look ahead).
        """
        m, k = com_m.shape[:2]
        if self.course.moving:  # a moving target has no point to pass
            return np.full(m, k + 1)
        count = self.points.shape[1]
        limit = np.full(m, k) if limit is None else np.asarray(limit)
        nxt = self.next[flights].copy()
        closest = self.closest_m[flights].copy()
        reached = self.reached_s[flights].copy()
        start = np.zeros(m, dtype=np.int64)
        done_at = np.where(nxt >= count, 0, k + 1)
        steps = np.arange(k)[None, :]
        while True:
            live = nxt < count
            if not live.any():
                break
            target = self.points[flights, np.minimum(nxt, count - 1)]
            distance = np.linalg.norm(com_m - target[:, None, :], axis=-1)
            valid = live[:, None] & (steps >= start[:, None]) & (steps < limit[:, None])
            hit = valid & (distance <= self.course.radius_m)
            any_hit = hit.any(axis=1)
            first = np.where(any_hit, hit.argmax(axis=1), k)
            before = valid & (steps <= first[:, None])
            approach = np.where(before, distance, np.inf).min(axis=1)
            closest = np.where(live, np.minimum(closest, approach), closest)
            if not any_hit.any():
                break
            rows = np.flatnonzero(any_hit)
            reached[rows, nxt[rows]] = (first_step + first[rows] + 1) * dt_s
            nxt[rows] += 1
            closest[rows] = np.inf
            start[rows] = first[rows] + 1
            finished = rows[nxt[rows] >= count]
            done_at[finished] = first[finished] + 1
        if commit:
            self.next[flights], self.closest_m[flights] = nxt, closest
            self.reached_s[flights] = reached
        return done_at


PATH_KINDS = ("sway", "wander")
"""How a moving target goes (PathShape.kind)."""


@dataclasses.dataclass(frozen=True)
class PathShape:
    """How a moving target's random path is drawn (TaskParams' follow_* keys)."""

    kind: str = "sway"
    """'sway': ahead at speed_m_s along x, swaying sideways by amplitude_m over
    period_s (a flower in the wind on a drifting stem); 'wander': ahead at
    speed_m_s, its heading wandering as two sines of periods period_s and 1.618
    period_s, each at half a sway's peak heading."""
    speed_m_s: float = 1.5
    """Its speed ahead, m/s."""
    amplitude_m: float = 0.15
    """Its sideways sway, m."""
    period_s: float = 2.0
    """Its sway's period, s."""
    lead_m: float = 0.3
    """How far ahead of the start's centre of mass it starts, m."""
    interval_s: float = 0.02
    """Time between the path's points, s."""


    @property
    def span_s(self) -> float:
        """How long its path runs: MAX_TARGETS points, interval_s apart, s (the
        target holds at its last point after it)."""
        return (MAX_TARGETS - 1) * self.interval_s


def draw_path(rng: np.random.Generator, shape: PathShape = PathShape()) -> np.ndarray:
    """(MAX_TARGETS, 3) a random path of a moving target, a point every
    shape.interval_s from time 0, relative to the start's centre of mass, m: it
    starts shape.lead_m straight ahead and goes as shape.kind says, its phases
    drawn from rng."""
    time = np.arange(MAX_TARGETS) * shape.interval_s
    omega = 2 * math.pi / shape.period_s
    path = np.zeros((len(time), 3))
    if shape.kind == "sway":
        phase = rng.uniform(0, 2 * math.pi)
        path[:, 0] = shape.lead_m + shape.speed_m_s * time
        path[:, 1] = shape.amplitude_m * (np.sin(omega * time + phase) - math.sin(phase))
        return path
    # wander: the heading at each interval's middle, each sine at half a sway's peak
    peak = 0.5 * math.atan(omega * shape.amplitude_m / shape.speed_m_s)
    phases = rng.uniform(0, 2 * math.pi, 2)
    middle = time[:-1] + 0.5 * shape.interval_s
    heading = peak * (np.sin(omega * middle + phases[0])
                      + np.sin(omega / 1.618 * middle + phases[1]))
    step = shape.speed_m_s * shape.interval_s
    path[0, 0] = shape.lead_m
    path[1:, 0] = shape.lead_m + np.cumsum(step * np.cos(heading))
    path[1:, 1] = np.cumsum(step * np.sin(heading))
    return path


def draw_paths(seed: int, count: int, shape: PathShape = PathShape()) -> np.ndarray:
    """(count, MAX_TARGETS, 3) count random paths drawn from seed, m."""
    rng = np.random.default_rng(seed)
    return np.stack([draw_path(rng, shape) for _ in range(count)])
