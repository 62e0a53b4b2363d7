"""The Python face of the ``papilio.drive`` plugin: the wing drive and network in C.

``papilio.drive`` (``csrc/drive/``) sets the butterfly's four servo
commands at every step from the flapping curve and the feathering network, and
keeps the flight's end and sums in ``plugin_state``, so that a model with it
flaps and flies with its network in MuJoCo's viewer, in ``mujoco.rollout`` or
in any C host, and a whole flight runs with no Python between its first and
last step. This module writes the plugin's config from papilio's parameters
(plugin_config, with_drive, standalone) and flies batches on it (CompiledFlights);
papilio.compiled.drive_state reads its state (the slots, read_state), whose names
this module gives too.

The Python path (papilio.flight.flights with papilio.control.controllers) stays the
reference and the place for experiments; the plugin is the fast path, held to
it by the tests: the flapping commands bit for bit, the network's outputs to
rounding (1e-12 rad).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import mujoco
from mujoco import batch as mjbatch
import numpy as np

from papilio import _native, parameters
from papilio.control import controllers, signals
from papilio.compiled.drive_state import (  # noqa: F401 (the state's names, here too)
    STATE_SLOTS, STATUS, STEPS, SCORE, POSITIVE_WORK, NET_WORK, COM0, FINAL_COM,
    FINAL_PITCH, FEATHER, AMPLITUDE, OFFSET, LAST_CONTROL, LAST_STEP, STARTED, NEXT_TARGET,
    CLOSEST, FEATHER_FROM, ABDOMEN, OBSERVED, COM, LAST_OBSERVED, PROGRESS, REWARD,
    INPUT_NAMES, WEIGHTS, STATUS_REASONS, Status, DriveState, read_state, reason)
from papilio.flight import course
from papilio.flight.flights import Flights
from papilio.flight.params import NUMERICAL, TIME, FlightParams
from papilio.flight.record import FlightRecord
from papilio.physics import engine_timer, flapping, model
from papilio.tasks import fitness

if TYPE_CHECKING:
    from papilio.config import schema as config

PLUGIN_NAME = "papilio.drive"
INSTANCE = "drive"
START_KEY = "start"
"""The keyframe of a flight's start in a standalone model."""
TARGET_BODY = "target"
"""The mocap body of a standalone model's moving target (config target_body)."""
TARGET_MARKER_M = 0.02
"""Radius of its sphere, m (seen, and grabbed to drag it, in MuJoCo's viewer)."""

FITNESS_NAMES = ("none", *fitness.FITNESSES)
_NO_LIMIT = 1e300
"""stroke_rate's stand-in for one unlimited rate (the config holds finite numbers)."""


class DriveError(ValueError):
    """The drive cannot be configured as asked; the message names the field."""


def _numbers(values) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def plugin_config(butterfly: model.ButterflyModel, curve: flapping.FlappingCurve,
                  flight: FlightParams,
                  controller: controllers.ControllerParams | None = None,
                  weights: np.ndarray | None = None, fitness_name: str = "none",
                  cruise: fitness.CruiseParams | None = None,
                  course_: course.Course | None = None,
                  target_body: str | None = None) -> dict[str, str]:
    """The papilio.drive config of a butterfly flying curve with flight's
    control period and limits, with controller's network and weights (None:
    feathering held at 0), keeping the sums of fitness_name, on course_'s
    waypoints or moving target's path (None: none); with target_body, the moving
    target is that mocap body instead (course_ gives its radius only)."""
    if fitness_name not in FITNESS_NAMES:
        raise DriveError(f"unknown fitness {fitness_name!r}; choose one of:"
                         f" {', '.join(FITNESS_NAMES)}")
    config = {
        "keyframes": _numbers(np.column_stack([curve.phase, curve.angle_rad])),
        "frequency": repr(float(curve.frequency_hz)),
        **parameters.plugin_config(butterfly.servo),
        "body": model.BODY,
        "flap": " ".join(model.FLAP_JOINTS),
        "feather": " ".join(model.FEATHER_JOINTS),
        **({"abdomen": model.ABDOMEN} if butterfly.abdomen_ctrl is not None else {}),
        **parameters.plugin_config(flight, ("control_dt_s", "command_shape", "duration_s",
                                            "altitude_limit_m", "divergence_speed_m_s")),
        "fitness": fitness_name,
    }
    # stroke_rate: the two limits, each inf (no limit) written as _NO_LIMIT
    rates = (flight.stroke_amplitude_rate_per_s, flight.stroke_offset_rate_rad_s)
    if any(math.isfinite(rate) for rate in rates):
        config["stroke_rate"] = _numbers([min(rate, _NO_LIMIT) for rate in rates])
    if fitness_name in fitness.VARIANTS:
        config["level_band"] = repr(fitness.Eq5().level_band_m)
    if fitness_name == "cruise":
        cruise = cruise or fitness.CruiseParams()
        config.update(parameters.plugin_config(
            cruise, ("altitude_tolerance_m", "target_speed_m_s", "speed_tolerance_m_s")
            + (("course_tolerance_m",) if cruise.course_tolerance_m > 0 else ())))
    if course_ is not None:
        config["target_radius"] = repr(float(course_.radius_m))
        if target_body is not None:
            config["target_body"] = target_body
        else:
            config["targets"] = _numbers(course_.points)
            if course_.moving:
                config["target_interval"] = repr(float(course_.interval_s))
    if controller is None:
        return config
    controller.validate()
    config.update(parameters.plugin_config(controller, ("kind",)))  # network
    if controller.kind == "mlp":
        config["layers"] = " ".join(str(n) for n in controller.layer_sizes)
        config.update(parameters.plugin_config(controller, ("inputs",)))
        config["scales"] = _numbers([signals.INPUTS[name].scale
                                     for name in controller.inputs])
        config.update(parameters.plugin_config(controller, ("outputs",)))
        if controller.mirror:
            config["mirror"] = "true"
        config.update(parameters.plugin_config(
            controller, ("flap_offset_range_rad", "flap_amplitude_range")))
    if weights is not None:
        weights = np.asarray(weights, dtype=float)
        if weights.ndim != 1 or len(weights) != controller.nweight:
            raise DriveError(f"weights: the {controller.describe()} needs"
                             f" {controller.nweight} numbers, got {weights.size}")
        if not np.all(np.isfinite(weights)):
            raise DriveError("weights must be finite")
        config["weights"] = _numbers(weights)
    return config


EXTERNAL = ("feathering_left", "feathering_right", "flap_offset_left", "flap_offset_right",
            "flap_amplitude_left", "flap_amplitude_right")
"""The commands a host sets through plugin_state at WEIGHTS in the external mode, in
order, each as an action in [-1, 1] that the drive maps onto its range: feathering
(rad), offset (rad), amplitude factor, each from [-1, 0] and [0, 1] linearly onto
[low, nominal] and [nominal, high] (0: nominal, the curve unmodulated, feathering 0)."""


def external(config: dict[str, str], controller: controllers.ControllerParams
             ) -> dict[str, str]:
    """config (plugin_config's, without a network) in the external mode: the host
    writes the EXTERNAL actions in [-1, 1] before each control period, mapped onto
    the ranges of controller's offset and amplitude (and the feathering joint's)."""
    if "network" in config:
        raise DriveError("the external mode replaces the network: give a config without one")
    return {**config, "network": "external",
            **parameters.plugin_config(controller, ("flap_offset_range_rad",
                                                    "flap_amplitude_range"))}


def with_drive(butterfly: model.ButterflyModel, config: dict[str, str],
               start: tuple[np.ndarray, np.ndarray] | None = None,
               target_m: np.ndarray | None = None) -> model.ButterflyModel:
    """The butterfly with a papilio.drive instance of config, recompiled; with
    start, (qpos, qvel) of a flight's start as the keyframe 'start'; with target_m,
    a mocap body TARGET_BODY there (world, m) for config target_body: a sphere of
    TARGET_MARKER_M that touches nothing."""
    spec = butterfly.spec.copy()
    if target_m is not None:
        target = spec.worldbody.add_body(name=TARGET_BODY, mocap=True, pos=list(target_m))
        target.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[TARGET_MARKER_M, 0, 0],
                        contype=0, conaffinity=0, rgba=[1.0, 0.5, 0.0, 0.8])
    spec.activate_plugin(PLUGIN_NAME)
    spec.add_plugin(name=INSTANCE, plugin_name=PLUGIN_NAME, active=True).config = config
    if start is not None:
        spec.add_key(name=START_KEY, time=0.0, qpos=list(start[0]), qvel=list(start[1]))
    try:
        compiled = spec.compile()
    except ValueError as error:
        raise DriveError(f"papilio.drive refused its config: {model.compile_reason(error)}"
                         ) from None
    return dataclasses.replace(butterfly, spec=spec, model=compiled)


def standalone(butterfly: model.ButterflyModel, curve: flapping.FlappingCurve,
               run_config: "config.RunConfig", weights: np.ndarray | None = None
               ) -> model.ButterflyModel:
    """The butterfly of a run config that flies on its own in any MuJoCo host:
    the drive with the config's network and weights (None: flapping only), the
    run's fitness summed (optimize.fitness, with weights), and the flight's
    start as keyframe 'start'. A moving target (the follow task) is the mocap body
    TARGET_BODY where the task's path starts; the drive reads it each control
    period, so a host (or a user dragging it in MuJoCo's viewer) moves it."""
    controller = run_config.controller if weights is not None else None
    fitness_name = run_config.optimize.fitness if weights is not None else "none"
    course_ = run_config.task.course if run_config.task.flies_course else None
    flights = Flights(butterfly, curve, run_config.flight, nthread=1)
    start = (flights.initial_qpos(), flights.initial_qvel())
    moving = course_ is not None and course_.moving
    target_m = flights.com(start[0]) + course_.points[0] if moving else None
    config = plugin_config(butterfly, curve, run_config.flight, controller, weights,
                           fitness_name, run_config.cruise, course_,
                           TARGET_BODY if moving else None)
    return with_drive(butterfly, config, start, target_m)


def instance(model_: mujoco.MjModel) -> int:
    """The index of the model's papilio.drive instance; raises if it has none."""
    i = mujoco.mj_name2id(model_, mujoco.mjtObj.mjOBJ_PLUGIN, INSTANCE)
    if i >= 0:
        return i
    raise DriveError("the model has no papilio.drive instance (build it with with_drive)")


def state_slice(model_: mujoco.MjModel) -> slice:
    """The drive's part of plugin_state."""
    i = instance(model_)
    start = int(model_.plugin_stateadr[i])
    return slice(start, start + int(model_.plugin_statenum[i]))


def curve_commands(model_: mujoco.MjModel, data: mujoco.MjData, time_s: np.ndarray
                   ) -> np.ndarray:
    """(k, 4) the plugin's flapping angle (rad), rate (rad/s), acceleration
    (rad/s^2) and feed-forward servo command (rad) at times time_s, unmodulated."""
    lib, index = _native.library(), instance(model_)
    out = np.empty((len(time_s), 4))
    for row, time in zip(out, np.asarray(time_s, dtype=float)):
        if lib.papilio_drive_curve(model_._address, data._address, index, float(time),
                                   row.ctypes.data) != 0:
            raise DriveError("the model's drive instance has no data (make an MjData first)")
    return out


MAX_CHUNK_S = 0.1
"""Physics time between looks at which flights have ended, s: a flight that
ends runs on at most this long (the plugin holds its sums)."""


def chunk_steps(flight: FlightParams) -> int:
    """Steps per Batch call: MAX_CHUNK_S, at least one step."""
    return max(1, int(math.floor(MAX_CHUNK_S / flight.dt_s + 1e-9)))


class CompiledFlights:
    """Batches of flights whose drive and network run in papilio.drive.

    The fast path of Flights.run for flights whose end is all that
    counts (an optimisation's): the record it returns holds no samples, only
    each flight's final state, steps, score, termination and servo work. The
    flights go a Batch.rollout call of MAX_CHUNK_S at a time (recording
    nothing), with no Python in between; those that ended are left out of the
    next call. A flight whose MuJoCo warning counters rise stops stepping there
    (as rollout does), a numerical failure, as on the Python path.

    Args:
      flights: the Python path's Flights (model, curve, parameters and start).
      controller: the network, or None to hold the feathering at 0.
      fitness_name: whose per-step terms the plugin sums into record.score
        ('none', or one of papilio.tasks.fitness.FITNESSES).
      cruise: the cruise fitness's parameters (its altitude tolerance).
      nthread: Batch threads including the caller's (0: one per CPU).
    """

    def __init__(self, flights: Flights,
                 controller: controllers.ControllerParams | None = None,
                 fitness_name: str = "none", cruise: fitness.CruiseParams | None = None,
                 nthread: int = 0):
        self.flights = flights
        self.controller = controller
        self.nthread = nthread
        config = plugin_config(flights.butterfly, flights.curve, flights.params, controller,
                               fitness_name=fitness_name, cruise=cruise, course_=flights.course)
        self.butterfly = with_drive(flights.butterfly, config)
        self._state = state_slice(self.butterfly.model)
        self.nweight = controller.nweight if controller is not None else 0
        self.ntarget = len(flights.course.targets_m) if flights.course is not None else 0
        # the plugin's own count of weights
        held = self._state.stop - self._state.start - WEIGHTS - 4 * self.ntarget
        if held != self.nweight:
            raise DriveError(f"the model's papilio.drive holds {held} weights; the network"
                             f" needs {self.nweight}")

    @engine_timer.untimed
    def run(self, weights: np.ndarray | None = None, n: int | None = None,
            progress=None, course_points: np.ndarray | None = None,
            start_velocity_m_s: np.ndarray | None = None) -> FlightRecord:
        """Fly one flight per row of weights (n flights without a network);
        course_points: (n, K, 3) a course for each flight, m, instead of the
        config's (it needs one, of K points); start_velocity_m_s: (n, 3) each
        flight's initial velocity (Flights.run).

        Returns:
          a FlightRecord without samples: final_com_m, final_pitch_rad, steps,
          score, terminated, failure, and the servos' work.
        """
        p, model_ = self.flights.params, self.butterfly.model
        if self.nweight:
            weights = controllers.weight_rows(weights, self.nweight,
                                               f"the {self.controller.describe()}")
            n = len(weights)
        elif n is None:
            raise DriveError("give n, the number of flights, for a drive without a network")
        sim = mjbatch.Batch(model_, nsim=n, nthread=self.nthread)
        sim.reset()
        sim.bind("qpos")[:] = self.flights.initial_qpos()
        sim.bind("qvel")[:] = self.flights.start_qvel(n, start_velocity_m_s)
        plugin_state = sim.bind("plugin_state")
        if self.nweight:
            start = self._state.start + WEIGHTS
            plugin_state[:, start:start + self.nweight] = weights
        points_at = self._state.start + WEIGHTS + self.nweight + self.ntarget
        if course_points is not None:
            course_points = np.asarray(course_points, dtype=float)
            if course_points.shape != (n, self.ntarget, 3):
                raise DriveError(f"course_points must be ({n}, {self.ntarget}, 3), the"
                                 f" flights' courses, got {course_points.shape}")
            plugin_state[:, points_at:points_at + 3 * self.ntarget] = course_points.reshape(n, -1)
        points = (plugin_state[:, points_at:points_at + 3 * self.ntarget]
                  .reshape(n, self.ntarget, 3).copy() if self.ntarget else None)
        sim.forward()
        warnings = sim.warning[:, :, 1]
        terminated, failure = [TIME] * n, [""] * n
        active, step, nstep, chunk = np.arange(n), 0, p.nstep, chunk_steps(p)
        # each flight's warnings so far, and their total: a chunk in which the total
        # stays is a chunk without warnings (most are), and costs no per-flight count
        seen = warnings.sum(axis=1)
        seen_total = int(seen.sum())
        while step < nstep and len(active):
            k = min(chunk, nstep - step)
            failed = {}
            try:
                sim.rollout(k, record=(), ids=active)
            except mjbatch.SimulationError as error:
                failed = {int(i): sim.error(int(i)) for i in error.ids}
            step += k
            status = plugin_state[active, self._state.start + STATUS]
            ended = status != 0
            total = int(warnings.sum())
            if total != seen_total:  # a warning ends its flight
                counts = warnings.sum(axis=1)
                warned = counts[active] > seen[active]
                seen, seen_total = counts, total
                ended |= warned
                for i in np.flatnonzero(warned & (status == 0)):
                    terminated[active[i]] = NUMERICAL
                    failure[active[i]] = "MuJoCo warning"
            for flight, message in failed.items():
                ended[np.flatnonzero(active == flight)] = True
                terminated[flight] = NUMERICAL
                failure[flight] = f"MuJoCo error: {message}"
            if ended.any():
                active = active[~ended]
            if progress:
                progress(step, nstep)
        end = read_state(plugin_state[:, self._state], self.nweight, self.ntarget)
        for flight in range(n):
            if end.status[flight]:
                terminated[flight], failure[flight] = reason(end.status[flight],
                                                             p.divergence_speed_m_s)
        record = _record(end, terminated, failure, p.dt_s, model_.nq)
        return dataclasses.replace(record, course_points_m=points)


def _record(end: DriveState, terminated: list[str], failure: list[str], dt_s: float,
            nq: int) -> FlightRecord:
    """A FlightRecord without samples from the plugin's end state."""
    n = len(end.steps)
    empty, sided = np.empty((n, 0)), np.empty((n, 0, 2))
    return FlightRecord(
        time_s=np.empty(0), qpos=np.empty((n, 0, nq)), com_m=np.empty((n, 0, 3)),
        velocity_m_s=np.empty((n, 0, 3)), pitch_rad=empty, flap_rad=np.empty((n, 0, 2)),
        feather_rad=np.empty((n, 0, 2)), flap_target_rad=np.empty(0),
        feather_target_rad=sided, aero_force_n=np.empty((n, 0, 3)),
        final_com_m=end.final_com_m, final_pitch_rad=end.final_pitch_rad,
        steps=end.steps, score=end.score, terminated=terminated, failure=failure,
        dt_s=dt_s, flap_amplitude=sided, flap_offset_rad=sided,
        positive_work_j=end.positive_work_j, net_work_j=end.net_work_j,
        course_reached_s=end.course_reached_s, course_closest_m=end.course_closest_m)
