"""Tasks by name (config section ``[task]``) and the config that chooses one.

Each task (papilio.tasks.task) brings its observation, its fitness, its
per-step reward, its termination and its episode start:

- ``cruise``: level flight at a target speed (the cruise fitness; the flight
  ends when it leaves the altitude band);
- ``waypoints``: pass a course of 3-D points in order, each within a radius
  (papilio.flight.course; the waypoints fitness; the flight ends when it passes the
  last point or leaves the altitude band; the controller sees the next point's
  direction and distance in the body frame);
- ``gust``: hold course and altitude through a gust (the ``[gust]`` section;
  the cruise fitness counting only the steps within the altitude tolerance and
  within cruise.course_tolerance_m of the straight course);
- ``follow``: follow a moving target on a seeded path (the follow_* keys; the
  follow fitness; the flight ends when it leaves the altitude band, not when it
  loses the target; the controller sees the target's direction and distance in
  the body frame, as the waypoints task's sees its next point).

``apply`` sets a config up for a task: its fitness, and, where the config
keeps the paper's network, an mlp with the task's inputs and per-side outputs.
``none`` (the default) leaves everything to ``optimize.fitness``, as before
tasks existed.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from papilio import parameters
from papilio.control import controllers, signals
from papilio.flight import course
from papilio.parameters import param
from papilio.tasks import task as task_
from papilio.tasks.task import CruiseTask, FollowTask, GustTask, Task, WaypointsTask

if TYPE_CHECKING:
    from papilio.config import schema as config
    from papilio.flight.params import FlightParams


class TaskError(ValueError):
    """An unknown task, or a config that does not fit its task; the message says what."""


TASKS: dict[str, Task] = {task.name: task for task in (CruiseTask(), WaypointsTask(), GustTask(),
                                                        FollowTask())}
"""The tasks by name (config ``task.name``, ``--task``)."""
NAMES = ("none", *TASKS)
MAX_TRAINING = 10_000
"""Most training courses, and most training starts, of an optimisation."""

DEFAULT_GUST = GustTask.default_gust
"""The gust task's gust where the config gives none (papilio.tasks.task.GustTask)."""
GUST_COURSE_TOLERANCE_M = GustTask.default_course_tolerance_m
"""The gust task's course tolerance where the config gives none, m."""


@dataclasses.dataclass(frozen=True)
class TaskParams:
    """The task of a run (config section ``[task]``)."""

    SECTION: ClassVar[str] = "task"
    """Its config section."""

    name: str = param("none", unit="", choices=NAMES, source="Ooe et al. (no task)",
                      doc="The task; 'none': no task, optimize.fitness decides.")
    targets_m: tuple[tuple[float, float, float], ...] = param(
        (), unit="m", bounds="[-1e4, 1e4]", plugin="targets", source="Assumption: none",
        doc="waypoints: the course's points, relative to the start's centre of mass, world"
            " frame (``--targets FILE`` reads them from a CSV).")
    radius_m: float = param(0.1, unit="m", bounds="(0, 1e4]", plugin="target_radius",
                            source="the target of 0.1 m",
                            doc="waypoints: how close to pass a point; follow: the distance to"
                                " the target at which a step's closeness is 1/2.")
    training_courses: int = param(
        0, unit="", bounds=f"[0, {MAX_TRAINING}]", source="Assumption: none",
        doc="waypoints: an optimisation scores each candidate by its mean H over this many random"
            " courses (papilio.flight.course.draws, of as many points as targets_m) instead of"
            " targets_m alone; 0: targets_m. A flight or a replay flies targets_m. follow: over"
            " this many random paths (papilio.flight.course.draw_paths) instead of the path of"
            " follow_seed.")
    follow_path: str = param(
        "sway", unit="", choices=course.PATH_KINDS,
        source="Assumption: a flower swaying in the wind, or a wandering insect",
        doc="follow: how the target moves. sway: ahead at follow_speed_m_s, swaying sideways"
            " by follow_amplitude_m over follow_period_s; wander: ahead at follow_speed_m_s, its"
            " heading wandering as two sines (periods follow_period_s and 1.618 times it), each"
            " at half a sway's peak heading.")
    follow_speed_m_s: float = param(
        course.PathShape.speed_m_s, unit="m/s", bounds="(0, 2]",
        source="the swallowtail's start, 1.5 m/s; at most the butterflies' 1-2 m/s cruise"
               " (Dudley 1990)",
        doc="follow: the target's speed ahead.")
    follow_amplitude_m: float = param(
        course.PathShape.amplitude_m, unit="m", bounds="[0, 10]",
        source="Assumption: a stem's sway of a few body lengths",
        doc="follow: the target's sideways sway.")
    follow_period_s: float = param(
        course.PathShape.period_s, unit="s", bounds="(0, 1e3]",
        source="Assumption: a flower's sway in a breeze, 0.5 Hz",
        doc="follow: the period of the target's sway (wander: of its slower turn).")
    follow_lead_m: float = param(
        course.PathShape.lead_m, unit="m", bounds="[0, 1e3]",
        source="Assumption: a few body lengths ahead",
        doc="follow: how far ahead of the start's centre of mass the target starts.")
    follow_interval_s: float = param(
        course.PathShape.interval_s, unit="s", bounds="(0, 60]", plugin="target_interval",
        source="Assumption: 50 points a second, a tenth of the sway's smallest period",
        doc="follow: the time between the path's points (256 of them: the path runs 255 times"
            " this, at least the flight time; papilio.drive interpolates linearly between"
            " them).")
    follow_seed: int = param(0, unit="", bounds="[0, inf)", source="Assumption",
                             doc="follow: the seed of the path a flight or a replay flies.")
    course_seed: int = param(0, unit="", bounds="[0, inf)", source="Assumption",
                             doc="The seed of those random courses.")
    course_leg_m: tuple[float, float] = param(
        course.LEG_M, unit="m", bounds="(0, 1e3]",
        source="Assumption: a few body lengths more than the 0.1 m radius",
        doc="The range [low, high] of a random course's leg lengths (training courses and"
            " the env's episodes; papilio.flight.course.WIDE: 0.3-1.5).")
    course_turn_deg: float = param(
        course.TURN_DEG, unit="deg", bounds="[0, 180]",
        source="Assumption: the 90 deg turn of a course target",
        doc="A random course's legs turn by up to this much from the one before, left or"
            " right (WIDE: 180).")
    course_climb_m: float = param(
        course.CLIMB_M, unit="m", bounds="[0, 1e3]", source="Assumption",
        doc="A random course's points rise or fall by up to this much from the one before"
            " (WIDE: 0.5).")
    training_starts: int = param(
        0, unit="", bounds=f"[0, {MAX_TRAINING}]", source="Assumption: none",
        doc="An optimisation scores each candidate by its mean H over this many starts, each"
            " with the initial velocity flight.initial_velocity_m_s plus a random offset along x"
            " (forward) and z (up) drawn uniformly within start_spread_m_s (seed start_seed),"
            " instead of that start alone; with training_courses, over every course from every"
            " start. 0: the start alone. A flight or a replay flies the start alone. For a"
            " network that must keep its H when the numerics change: a single flight's H may"
            " hang on one trajectory, which any change tips (docs/guides/fast-mode.md).")
    start_seed: int = param(0, unit="", bounds="[0, inf)", source="Assumption",
                            doc="The seed of those starts.")
    start_spread_m_s: float = param(0.1, unit="m/s", bounds="(0, 1e3]",
                                    source="Assumption: 0.1 m/s, 7 % of the cruise study's"
                                           " 1.5 m/s",
                                    doc="Half-width of the uniform offsets of those starts'"
                                        " velocity.")

    def validate(self) -> None:
        if self.name not in NAMES:
            raise TaskError(f"task.name: unknown task {self.name!r}; choose one of:"
                            f" {', '.join(NAMES)}")
        parameters.check(self, self.SECTION, TaskError)
        low, high = self.course_leg_m
        if low > high:
            raise TaskError(f"task.course_leg_m must be [low, high] with low <= high, got"
                            f" [{low:g}, {high:g}]")
        if self.name == "waypoints":
            try:
                self.course.validate()
            except course.CourseError as error:
                raise TaskError(f"the waypoints task: {error}") from None
        elif self.targets_m:
            raise TaskError(f"task.targets_m belongs to the waypoints task, not {self.name!r}")
        elif self.training_courses and self.name != "follow":
            raise TaskError("task.training_courses belongs to the waypoints and follow tasks,"
                            f" not {self.name!r}")

    @property
    def course(self) -> course.Course:
        """The course of the targets; the follow task's: its moving target's path
        (follow_seed's)."""
        if self.name == "follow":
            points = course.draw_path(np.random.default_rng(self.follow_seed), self.path_shape)
            return course.Course(tuple(map(tuple, points.tolist())), self.radius_m,
                                 float(self.follow_interval_s))
        return course.Course(tuple(tuple(float(v) for v in p) for p in self.targets_m),
                             self.radius_m)

    @property
    def course_shape(self) -> course.CourseShape | course.PathShape:
        """How its random courses are drawn (the follow task's: path_shape)."""
        if self.name == "follow":
            return self.path_shape
        return course.CourseShape(tuple(map(float, self.course_leg_m)),
                                  float(self.course_turn_deg), float(self.course_climb_m))

    @property
    def path_shape(self) -> course.PathShape:
        """How the follow task's paths are drawn."""
        return course.PathShape(self.follow_path, float(self.follow_speed_m_s),
                                float(self.follow_amplitude_m), float(self.follow_period_s),
                                float(self.follow_lead_m), float(self.follow_interval_s))

    @property
    def flies_course(self) -> bool:
        return self.name != "none" and TASKS[self.name].course

    def training_points(self) -> np.ndarray | None:
        """(training_courses, K, 3) the random courses an optimisation scores
        candidates on, m; None to score them on targets_m (the task's
        training_courses())."""
        return TASKS[self.name].training_courses(self) if self.name in TASKS else None

    def training_velocities(self, flight: "FlightParams") -> np.ndarray | None:
        """(training_starts, 3) the initial velocities an optimisation scores
        candidates from, m/s; None to score them from the flight's own start
        (papilio.tasks.task.training_velocities)."""
        return task_.training_velocities(self, flight)

    def training_conditions(self, flight: "FlightParams"
                            ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The N conditions an optimisation scores each candidate on, as
        (courses (N, K, 3) m or None, start velocities (N, 3) m/s or None):
        every training course from every training start, or either alone;
        (None, None) for the run's own course and start (the task's training_start())."""
        start = (TASKS[self.name].training_start(self, flight) if self.name in TASKS
                 else task_.training_start(self, flight))
        return start.points_m, start.velocity_m_s


def check(run_config: "config.RunConfig") -> None:
    """Raise TaskError where the config does not fit its task."""
    params = run_config.task
    params.validate()
    uses_target = [name for name in run_config.controller.inputs
                   if signals.INPUTS[name].course] if run_config.controller.kind == "mlp" \
        else []
    if uses_target and not params.flies_course:
        raise TaskError(f"controller input {uses_target[0]!r} needs a course: task.name ="
                        " 'waypoints' with task.targets_m, or 'follow'")
    if params.name == "follow":
        span = params.path_shape.span_s
        if run_config.flight.duration_s > span * (1 + 1e-9):
            raise TaskError(f"task.follow_interval_s: the follow task's path runs"
                            f" {course.MAX_TARGETS - 1} x {params.follow_interval_s:g} s ="
                            f" {span:g} s, shorter than flight.duration_s"
                            f" ({run_config.flight.duration_s:g} s); raise it to at least"
                            f" {run_config.flight.duration_s / (course.MAX_TARGETS - 1):.6g} s")
    if params.name == "none":
        for name in ("waypoints", "follow"):
            if run_config.optimize.fitness == name:
                raise TaskError(f"optimize.fitness {name!r} needs the {name} task"
                                f" (task.name = {name!r}, --task {name})")
        return
    task = TASKS[params.name]
    if run_config.optimize.fitness != task.fitness:
        raise TaskError(f"the {task.name} task scores with optimize.fitness {task.fitness!r},"
                        f" not {run_config.optimize.fitness!r}")
    if task.gust and run_config.aero.gust.kind == "none":
        raise TaskError("the gust task needs a gust: a [gust] section with kind 1-cos or"
                        " sharp-edged")


def apply(run_config: "config.RunConfig", name: str,
          targets_m: tuple[tuple[float, float, float], ...] | None = None
          ) -> "config.RunConfig":
    """run_config set up for task name: [task], its fitness, for a config that
    keeps the paper's network the task's mlp, for the gust task a gust and a
    course tolerance where it has none; with targets_m, the course's points."""
    if name not in NAMES:
        raise TaskError(f"unknown task {name!r}; choose one of: {', '.join(NAMES)}")
    task_params = dataclasses.replace(run_config.task, name=name)
    if targets_m is not None:
        task_params = dataclasses.replace(task_params, targets_m=tuple(targets_m))
    changes = {"task": task_params}
    if name != "none":
        task = TASKS[name]
        changes["optimize"] = dataclasses.replace(run_config.optimize, fitness=task.fitness)
        if run_config.controller.kind == "paper":
            default = controllers.ControllerParams()
            for key in ("inputs", "outputs"):
                if getattr(run_config.controller, key) != getattr(default, key):
                    raise TaskError(
                        f"controller.{key} applies to controller.kind = 'mlp': set kind ="
                        f" 'mlp' to choose them, or leave them out for the {name} task's")
            # a mirrored network takes the shared outputs, each then set per wing
            outputs = (signals.SHARED_OUTPUTS if run_config.controller.mirror
                       else task.outputs)
            changes["controller"] = dataclasses.replace(
                run_config.controller, kind="mlp", inputs=task.inputs, outputs=outputs)
        if task.gust:
            if run_config.aero.gust.kind == "none":
                changes["aero"] = dataclasses.replace(run_config.aero, gust=DEFAULT_GUST)
            if run_config.cruise.course_tolerance_m == 0:
                changes["cruise"] = dataclasses.replace(
                    run_config.cruise, course_tolerance_m=GUST_COURSE_TOLERANCE_M)
    configured = dataclasses.replace(run_config, **changes)
    configured.validate()
    return configured


def check_weights(trained: "config.RunConfig", flown: str) -> None:
    """Raise TaskError if weights trained under config trained are flown for another task."""
    if trained.task.name != flown:
        raise TaskError(f"these weights were trained for task {trained.task.name!r}, not"
                        f" {flown!r}: fly them with --task {trained.task.name}, or train a"
                        f" network for {flown!r}")

