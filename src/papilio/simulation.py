"""Flights in batch: n flights of one butterfly on threads with mujoco.Batch.

Each control step the controller is called once for all running flights; the
physics steps in between run in C (``Batch.rollout``) with the flapping servo
commands computed from the flapping curve a window at a time. A flight stops on
its own when its altitude leaves the band of Ooe et al. (|z - z0| > 0.5 m), when
its time is up, or on numerical failure (non-finite state, divergence, a MuJoCo
warning or error). Results are bit-identical at any thread count.

Memory: the samples are kept whole in the returned record, or, given a sink,
handed to it in blocks of a bounded window, so that a flight of any length runs
in memory that does not grow with it.

A controller may also modulate each flight's flapping (controllers.Command):
the flight's servo then follows its own curve q_c + a (q(t) - q_c) + d, the
offset d and amplitude factor a ramped linearly over each control step from
their old values to the new ones, with the feed-forward of the ramped curve
(_FlapModulation). On request a flight also sums the mechanical work of its
hinge servos (servo_power).
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Callable, Protocol

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from papilio import controllers, engine_timer, flapping
from papilio import course as course_
from papilio.model import ButterflyModel, ServoParams

# termination reasons
TIME = "time"
ALTITUDE = "altitude"
NUMERICAL = "numerical_failure"
COMPLETE = "course_complete"
"""A flight with a course ends when it has passed its last point."""

_OPEN_LOOP_CHUNK_S = 1.0
"""Physics time per rollout call when the controller is open loop, s."""
_MAX_CHUNK_STEPS = 12_000
"""Most physics steps per rollout call (1 s at the paper's dt): bounds the memory
of a call's recorded states, whatever dt, control_dt_s or record_dt_s are."""
_WINDOW_SAMPLES = 1000
"""Samples held between hand-overs to a sink, beyond those of one rollout call."""
MIN_DT_S = 1e-6
"""Smallest physics time step, s (the paper's is 83 times larger; the tightest
stability bound, the servos', is 2e-4 s)."""
MAX_DT_S = 0.01
"""Largest physics time step, s."""


class StepScore(Protocol):
    """Per-step terms of a flight score, from the centre-of-mass track."""

    def __call__(self, forward_m: np.ndarray, altitude_m: np.ndarray) -> np.ndarray:
        """Centre-of-mass x and z relative to the start after each of k steps of m
        flights, (m, k) each -> (m, k) terms."""
        ...


class SimulationError(ValueError):
    """A flight parameter is invalid; the message names it."""


class SampleSink(Protocol):
    """Takes a flight's samples in blocks, in order, while the flights run."""

    def write(self, block: "FlightRecord", first_sample: int) -> None:
        """block holds samples first_sample, first_sample + 1, ... of every flight
        (its time_s, qpos, com_m, ... fields); its final_*, steps, score and
        terminated fields are not final yet. Its arrays may be views of buffers
        that the flights go on to overwrite: a sink copies what it keeps."""
        ...


class _Discard:
    """A sink that drops every sample: for flights whose end is all that counts."""

    def write(self, block: "FlightRecord", first_sample: int) -> None:
        pass


DISCARD: SampleSink = _Discard()
"""Keeps no samples: the record keeps its final_*, steps, score and terminated."""


class Tee:
    """A sink that hands every block to each of several sinks, in order."""

    def __init__(self, *sinks: SampleSink):
        self.sinks = sinks

    def write(self, block: "FlightRecord", first_sample: int) -> None:
        for sink in self.sinks:
            sink.write(block, first_sample)


@dataclasses.dataclass(frozen=True)
class FlightParams:
    """How one flight is run."""

    duration_s: float = 10.0
    """Flight time, s. Source: Ooe et al."""
    dt_s: float = 1e-4 / 1.2
    """Physics time step, s. Source: Ooe et al. (120 000 steps per 10 s)."""
    control_dt_s: float = 1e-3
    """Controller period, s; a multiple of dt_s. Assumption: 100 calls per wingbeat."""
    record_dt_s: float = 1e-3
    """Sample interval of the stored trajectory, s; a multiple of dt_s."""
    altitude_limit_m: float = 0.5
    """A flight ends when |altitude - start| exceeds this, m. Source: Ooe et al."""
    initial_pitch_rad: float = 0.0
    """Body pitch at the start, nose up positive, rad. Assumption: level."""
    initial_velocity_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Body velocity at the start, world frame, m/s. Assumption: at rest."""
    divergence_speed_m_s: float = 100.0
    """A body speed above this counts as numerical failure, m/s. Assumption."""
    stroke_amplitude_rate_per_s: float = math.inf
    """The most a controller's flapping amplitude factor changes per second, 1/s;
    inf: each control step may jump to any factor. A command beyond it is met
    over as many control steps as it takes. Without a limit, a controller's
    first command reshapes the stroke within one control step (on the
    swallowtail, amplitude 1.6 from the curve's 1 moves the target 30 deg in
    1 ms), and the flight's track then depends on the time step up to 66 times
    more than an unmodulated flight's (README, "Fast mode"). Assumption for
    studies: 10 /s, the whole 0.6-1.6 range in one 10 Hz wingbeat."""
    stroke_offset_rate_rad_s: float = math.inf
    """The same for the flapping offset, rad/s (config: stroke_offset_rate_deg_s).
    The joint's range comes first: where a growing amplitude would take the
    stroke out of the joint, the offset moves further than this to keep it in."""

    def steps(self, interval_s: float, name: str) -> int:
        """interval_s as a whole number of physics steps; raises if it is not one."""
        steps = round(interval_s / self.dt_s)
        if steps < 1 or not math.isclose(steps * self.dt_s, interval_s, rel_tol=1e-6):
            raise SimulationError(
                f"flight.{name} ({interval_s} s) must be a whole multiple of flight.dt_s"
                f" ({self.dt_s} s)")
        return steps

    def validate(self) -> None:
        for name in ("duration_s", "dt_s", "control_dt_s", "record_dt_s", "altitude_limit_m",
                     "divergence_speed_m_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SimulationError(f"flight.{name} must be a number > 0, got {value!r}")
        for name, key, unit, shown in (
                ("stroke_amplitude_rate_per_s", "stroke_amplitude_rate_per_s", "1/s", 1.0),
                ("stroke_offset_rate_rad_s", "stroke_offset_rate_deg_s", "deg/s",
                 180 / math.pi)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0 and not math.isnan(value)):
                given = value * shown if isinstance(value, (int, float)) else value
                raise SimulationError(f"flight.{key} must be a number > 0 ({unit}; inf: no"
                                      f" limit), got {given!r}")
        if not MIN_DT_S <= self.dt_s <= MAX_DT_S:
            raise SimulationError(f"flight.dt_s must be in [{MIN_DT_S:g}, {MAX_DT_S:g}] s,"
                                  f" got {self.dt_s}")
        self.steps(self.control_dt_s, "control_dt_s")
        self.steps(self.record_dt_s, "record_dt_s")
        if self.duration_s < self.record_dt_s:
            raise SimulationError(f"flight.duration_s must be at least flight.record_dt_s"
                                  f" ({self.record_dt_s} s), got {self.duration_s}")
        if abs(self.initial_pitch_rad) >= math.pi / 2:
            raise SimulationError("flight.initial_pitch_deg must be within (-90, 90) deg")
        if len(self.initial_velocity_m_s) != 3:
            raise SimulationError("flight.initial_velocity_m_s must be 3 numbers")

    @property
    def nstep(self) -> int:
        return max(1, round(self.duration_s / self.dt_s))

    @property
    def nsample(self) -> int:
        """Samples of a flight's record, the start included."""
        return self.nstep // round(self.record_dt_s / self.dt_s) + 1

    def sample_bytes(self, nq: int, nv: int) -> int:
        """Bytes one flight's samples take in memory (an upper bound of what
        trajectory.npz holds uncompressed): float64 qpos, qvel and 22 numbers of
        time, track, velocity, angles, commands, stroke modulation and force per
        sample."""
        return self.nsample * 8 * (nq + nv + 22)


@dataclasses.dataclass
class FlightRecord:
    """The recorded flights: n flights, samples every record_dt_s.

    Sample 0 is the start; a flight's samples after its end are NaN.
    Positions are relative to the start, world frame: x forward, z up.
    """

    time_s: np.ndarray
    """(S,) sample times, s."""
    qpos: np.ndarray
    """(n, S, nq) the model's state vector at each sample (NaN after the end):
    the full pose, for renderers and exporters."""
    com_m: np.ndarray
    """(n, S, 3) body centre of mass relative to its start, m."""
    velocity_m_s: np.ndarray
    """(n, S, 3) body centre-of-mass velocity, m/s."""
    pitch_rad: np.ndarray
    """(n, S) body pitch, nose up positive, rad."""
    flap_rad: np.ndarray
    """(n, S, 2) flapping angle of the left and right wing, rad."""
    feather_rad: np.ndarray
    """(n, S, 2) feathering angle of the left and right wing, rad."""
    flap_target_rad: np.ndarray
    """(S,) the flapping curve at the sample times, rad."""
    feather_target_rad: np.ndarray
    """(n, S, 2) the controller's feathering command of the left and right wing, rad."""
    aero_force_n: np.ndarray
    """(n, S, 3) total aerodynamic force on the butterfly, world frame, N: that of
    the step ending at the sample, computed at the state it started from."""
    final_com_m: np.ndarray
    """(n, 3) body centre of mass at the flight's last step, relative to its start, m."""
    final_pitch_rad: np.ndarray
    """(n,) body pitch at the flight's last step, rad."""
    steps: np.ndarray
    """(n,) physics steps each flight ran."""
    score: np.ndarray
    """(n,) sum of the run's per-step score over each flight's steps (0 without one)."""
    terminated: list[str]
    """Why each flight ended: 'time', 'altitude' or 'numerical_failure'."""
    failure: list[str]
    """For numerical failures, what failed; '' otherwise."""
    dt_s: float
    flap_amplitude: np.ndarray | None = None
    """(n, S, 2) each flight's flapping amplitude factor of the left and right
    wing (1 without modulation)."""
    flap_offset_rad: np.ndarray | None = None
    """(n, S, 2) each flight's flapping offset of each wing, rad (0 without modulation)."""
    flap_centre_rad: float = 0.0
    """Centre of the curve's stroke (mid-range), rad: the amplitude's pivot."""
    positive_work_j: np.ndarray | None = None
    """(n,) positive mechanical work of the four hinge servos over each flight, J
    (servo_power); None unless the flights were run with power=True."""
    net_work_j: np.ndarray | None = None
    """(n,) their net work, J; None unless run with power=True."""
    course_reached_s: np.ndarray | None = None
    """(n, K) when each flight passed each point of its course, s (NaN: not);
    None without a course."""
    course_closest_m: np.ndarray | None = None
    """(n,) each flight's closest approach to the first point it did not pass, m
    (inf once it passed them all); None without a course."""
    course_points_m: np.ndarray | None = None
    """(n, K, 3) the points each flight flew, m; None without a course."""

    @property
    def sim_time_s(self) -> np.ndarray:
        return self.steps * self.dt_s

    @property
    def flight_flap_target_rad(self) -> np.ndarray:
        """(n, S, 2) each flight's own flapping target of each wing, rad: the curve
        as the controller modulated it (flap_target_rad, bit for bit, where it did not)."""
        return _modulated(self.flap_target_rad[:, None], self.flap_amplitude,
                          self.flap_offset_rad, self.flap_centre_rad)

    def last(self, flight: int) -> int:
        """Index of the flight's last valid sample."""
        valid = np.flatnonzero(np.isfinite(self.com_m[flight, :, 0]))
        return int(valid[-1])


def servo_power(model: mujoco.MjModel, actuator_force: np.ndarray,
                qvel: np.ndarray) -> np.ndarray:
    """Mechanical power of the hinge servos in each step: positive and net, W.

    A servo is a position actuator (force F = kp (ctrl - q), computed at the state
    the step starts from) plus the joint's damping D, which MuJoCo's Euler
    integrator applies at the velocity v the step ends with. The joint moves by
    dt v in the step, so P = (gear F - D v) v per servo is exactly the work of
    the step over dt. Positive: the sum over the servos of max(P, 0), as if no
    negative work were stored elastically; net: the sum of P.

    Args:
      model: the model (its actuators act on hinge joints).
      actuator_force: (..., nu) MjData.actuator_force recorded after each step.
      qvel: (..., nv) MjData.qvel recorded after each step.

    Returns:
      (..., 2) positive and net power, W.
    """
    dof = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    velocity = qvel[..., dof]
    power = (model.actuator_gear[:, 0] * actuator_force
             - model.dof_damping[dof] * velocity) * velocity
    return np.stack([np.maximum(power, 0.0).sum(axis=-1), power.sum(axis=-1)], axis=-1)


def body_pitch(quat: np.ndarray) -> np.ndarray:
    """Nose-up pitch of bodies with orientation quat (..., 4) (w, x, y, z): the
    elevation of the body's x axis above the horizontal, rad."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    nose_x, nose_y, nose_z = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)
    return np.arctan2(nose_z, np.hypot(nose_x, nose_y))


def body_roll(quat: np.ndarray) -> np.ndarray:
    """Roll (bank) of bodies with orientation quat (..., 4) (w, x, y, z), right wing
    down positive: the angle about the body's x axis, atan2 of the heights of its
    left (y) and up (z) axes, rad."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return np.arctan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (np.cross costs more than the physics at this size)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def _conjugate(quat: np.ndarray) -> np.ndarray:
    """The inverse rotations of unit quaternions quat (..., 4) (w, x, y, z)."""
    return quat * np.array([1.0, -1.0, -1.0, -1.0])


def _rotate(quat: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """Rotate vectors (3,) or (..., 3) by unit quaternions quat (..., 4) (w, x, y, z)."""
    u = quat[..., 1:]
    t = 2 * _cross(u, np.broadcast_to(vector, u.shape))
    return vector + quat[..., :1] * t + _cross(u, t)


def _rotate_unnormalised(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """q v q* for any quaternion q (a quadratic form in q; equals R(q) v when |q| = 1)."""
    w, x, y, z = q
    matrix = np.array([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])
    return matrix @ v


class Flights:
    """Runs batches of flights of one butterfly model.

    Args:
      butterfly: the compiled model; its timestep must equal params.dt_s.
      curve: the flapping curve both wings follow.
      params: how each flight runs.
      nthread: Batch threads including the caller's (0: one per CPU).
    """

    def __init__(self, butterfly: ButterflyModel, curve: flapping.FlappingCurve,
                 params: FlightParams, nthread: int = 0,
                 course: course_.Course | None = None):
        params.validate()
        if course is not None:
            try:
                course.validate()
            except course_.CourseError as error:
                raise SimulationError(str(error)) from None
        model = butterfly.model
        if not math.isclose(model.opt.timestep, params.dt_s, rel_tol=1e-12):
            raise SimulationError(
                f"the model's timestep {model.opt.timestep} s differs from flight.dt_s"
                f" {params.dt_s} s: build the model with timestep_s=flight.dt_s")
        try:
            curve.check_within(butterfly.butterfly.flap_range_rad)
        except flapping.FlappingError as error:
            raise SimulationError(str(error)) from None
        self.butterfly = butterfly
        self.curve = curve
        self.params = params
        self.nthread = nthread
        self.course = course
        """The waypoints each flight flies (observed, tracked, ended on); None: none."""
        self.control_steps = params.steps(params.control_dt_s, "control_dt_s")
        self.record_steps = params.steps(params.record_dt_s, "record_dt_s")
        body = model.body(butterfly.body_id)
        self._body_ipos = body.ipos.copy()
        self._com_forms = self._quadratic_forms(self._body_ipos)
        # rows x and z of the rotation matrix: the forms of its columns R e_j
        self._rotation_forms = np.concatenate([self._quadratic_forms(axis)
                                               for axis in np.eye(3)], axis=1)
        # the body-frame arm's velocity w x ipos as a matrix product w @ arm_cross
        self._arm_cross = _cross(np.eye(3), self._body_ipos)
        self._qpos0 = self.initial_qpos()
        self._com0 = self._com(self._qpos0)  # the start's centre of mass, world, m
        self._qvel0 = self.initial_qvel()
        self._commands = _FlapCommands(butterfly, curve, params.dt_s, params.nstep)

    def initial_qpos(self) -> np.ndarray:
        """qpos at the start: the model's pose, the body pitched, the wings on the curve."""
        model, b = self.butterfly.model, self.butterfly
        qpos = model.qpos0.copy()
        pitch = self.params.initial_pitch_rad
        # nose up is a negative rotation about the body's y axis (y points left)
        qpos[3:7] = [math.cos(pitch / 2), 0.0, -math.sin(pitch / 2), 0.0]
        qpos[b.flap_qpos] = self.curve.angle(0.0)
        return qpos

    def initial_qvel(self) -> np.ndarray:
        qvel = np.zeros(self.butterfly.model.nv)
        qvel[0:3] = self.params.initial_velocity_m_s
        dof = [self.butterfly.model.jnt_dofadr[self.butterfly.model.joint(j).id]
               for j in ("flap_left", "flap_right")]
        qvel[dof] = self.curve.rate(0.0)
        return qvel

    def rollout_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """The flapping-only flight as ``mujoco.rollout.rollout``'s inputs: the
        start's full physics state (mjSTATE_FULLPHYSICS) and (1, nstep, nu)
        controls, every step's flapping servo command and feathering 0."""
        model, b = self.butterfly.model, self.butterfly
        data = mujoco.MjData(model)
        data.qpos[:], data.qvel[:] = self.initial_qpos(), self.initial_qvel()
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, data, state, spec)
        control = np.zeros((1, self.params.nstep, model.nu))
        control[0][:, b.flap_ctrl] = self._commands.flap(0, self.params.nstep)[:, None]
        return state, control

    def start_qvel(self, n: int, start_velocity_m_s: np.ndarray | None = None) -> np.ndarray:
        """(n, nv) qvel at the start of n flights, each with its own initial
        velocity of the body (start_velocity_m_s, (n, 3) m/s) if given."""
        qvel = np.repeat(self._qvel0[None], n, axis=0)
        if start_velocity_m_s is not None:
            start_velocity_m_s = np.asarray(start_velocity_m_s, dtype=float)
            if start_velocity_m_s.shape != (n, 3):
                raise SimulationError(f"start_velocity_m_s must be ({n}, 3), one velocity per"
                                      f" flight, got {start_velocity_m_s.shape}")
            qvel[:, 0:3] = start_velocity_m_s
        return qvel

    def _com(self, qpos: np.ndarray) -> np.ndarray:
        return qpos[..., 0:3] + _rotate(qpos[..., 3:7], self._body_ipos)

    def _com_velocity(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        # free joint: linear velocity of the frame origin (world), angular in
        # the body frame; the com moves with v + w x (R ipos)
        arm = _rotate(qpos[..., 3:7], self._body_ipos)
        omega = _rotate(qpos[..., 3:7], qvel[..., 3:6])
        return qvel[..., 0:3] + _cross(omega, arm)

    def _com_velocity_xz(self, qpos: np.ndarray, qvel: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
        """x and z of the centre of mass's velocity of m flights, (m,) each, m/s: the
        controller's inputs, cheaper than _com_velocity for a few flights (its
        value to rounding): v + R (w_body x ipos), R's rows as quadratic forms."""
        quat = qpos[:, 3:7]
        rows = np.einsum("njkl,nl->nkj", (quat @ self._rotation_forms).reshape(
            len(quat), 3, 2, 4), quat)
        velocity = np.einsum("nkj,nj->nk", rows, qvel[:, 3:6] @ self._arm_cross)
        return qvel[:, 0] + velocity[:, 0], qvel[:, 2] + velocity[:, 1]

    def _com_xz(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x and z of the body's centre of mass, the two the flight checks every step.

        For a unit quaternion q, (R(q) ipos)_i = q^T A_i q with A_i a constant
        4 x 4 matrix, so both come from one matrix product (cheaper here than a
        rotation written out element by element).
        """
        quat = qpos[..., 3:7]
        quadratic = (quat @ self._com_forms).reshape(*quat.shape[:-1], 2, 4)
        offset = np.einsum("...ij,...j->...i", quadratic, quat)
        return qpos[..., 0] + offset[..., 0], qpos[..., 2] + offset[..., 1]

    @staticmethod
    def _quadratic_forms(vector: np.ndarray) -> np.ndarray:
        """(4, 8): the matrices A_x and A_z side by side, (R(q) v)_i = q^T A_i q."""
        forms = np.zeros((2, 4, 4))
        basis = np.eye(4)
        for a in range(4):
            for b in range(4):  # polarise: q^T A q = R(q) v for unit q, symmetric A
                q_sum = basis[a] + basis[b]
                q_diff = basis[a] - basis[b]
                value = (_rotate_unnormalised(q_sum, vector)
                         - _rotate_unnormalised(q_diff, vector)) / 4
                forms[:, a, b] = value[[0, 2]]
        return np.concatenate([forms[0], forms[1]], axis=1)

    @engine_timer.untimed
    def run(self, n: int, controller: controllers.Controller | None = None,
            progress: Callable[[int, int], None] | None = None,
            score: StepScore | None = None, sink: SampleSink | None = None,
            power: bool = False, course_points: np.ndarray | None = None,
            start_velocity_m_s: np.ndarray | None = None) -> FlightRecord:
        """Run n flights from the same start; returns their record.

        Args:
          n: number of flights (the controller tells them apart).
          controller: the feathering controller (it may modulate the flapping
            too); None holds feathering at 0.
          progress: called as progress(steps_done, steps_total) after each chunk.
          score: per-step terms summed into record.score over every physics step
            each flight lives (e.g. the fitness of eq. 5).
          sink: takes the samples in blocks as the flights go (every sample of
            params.nsample, NaN after a flight's end); the returned record then
            holds none. None keeps them all in the record, if memory allows.
          power: also record the servos' forces and sum their work over each
            flight (record.positive_work_j, net_work_j; servo_power).
          course_points: (n, K, 3) a course for each flight, m, instead of the
            Flights' course's points (which it needs, for its radius).
          start_velocity_m_s: (n, 3) each flight's initial velocity of the body
            (world frame, m/s) instead of params.initial_velocity_m_s; the pose
            and the wings' start stay the same.

        Raises:
          SimulationError: the samples kept in memory would not fit in it, or a
            controller that is not closed loop modulates the flapping.
        """
        controller = controller or controllers.ZeroFeathering()
        p, b, model = self.params, self.butterfly, self.butterfly.model
        nstep = p.nstep
        chunk = self.control_steps
        if not controller.closed_loop:
            chunk = max(chunk, self.record_steps * max(1, round(
                _OPEN_LOOP_CHUNK_S / p.record_dt_s)))
        chunk = min(chunk, _MAX_CHUNK_STEPS)
        if sink is None:
            _check_memory(n * p.sample_bytes(model.nq, model.nv), n, p)
        feather_lo, feather_hi = b.butterfly.feather_range_rad

        sim = mjbatch.Batch(model, nsim=n, nthread=self.nthread)
        sim.reset()
        qvel0 = self.start_qvel(n, start_velocity_m_s)
        sim.bind("qpos")[:] = self._qpos0
        sim.bind("qvel")[:] = qvel0
        sim.forward()

        window = p.nsample if sink is None else min(
            p.nsample, chunk // self.record_steps + 2 + _WINDOW_SAMPLES)
        raw = _Raw(n, window, model.nq, model.nv, power)
        if course_points is not None and self.course is None:
            raise SimulationError("course_points need Flights with a course (its radius)")
        progress_ = (course_.Progress(n, self.course, course_points)
                     if self.course is not None else None)
        raw.course = progress_
        raw.store(np.arange(n), 0, self._qpos0, qvel0,
                  sim.bind("qfrc_passive")[:, 0:3], 0.0, _UNMODULATED)
        raw.final_qpos[:] = self._qpos0
        com0 = self._com0
        active = np.arange(n)
        feather = np.zeros((n, 2))  # left, right
        modulation = _FlapModulation(n, self.curve, b.butterfly.flap_range_rad,
                                     self.control_steps, p.dt_s,
                                     (p.stroke_amplitude_rate_per_s, p.stroke_offset_rate_rad_s))
        modulated = False  # whether the controller has sent a Command
        observes_velocity = getattr(controller, "observes_velocity", False)
        state = np.broadcast_to(self._qpos0, (n, model.nq))  # qpos of the active flights
        # and their qvel, for a controller that observes velocities
        velocity = qvel0 if observes_velocity else None
        altitude = np.zeros(n)  # their centre-of-mass height above the start
        warnings = sim.warning[:, :, 1]
        step = 0
        while step < nstep and len(active):
            k = min(chunk, nstep - step)
            if controller.closed_loop:  # a chunk never spans a control step
                k = min(k, self.control_steps - step % self.control_steps)
            if (step + k) // self.record_steps >= raw.base + window:
                self._hand_over(raw, sink, com0, step // self.record_steps + 1)
            if step == 0 or (controller.closed_loop and step % self.control_steps == 0):
                output = controller(self._observe(step, active, state, altitude, velocity,
                                                  progress_))
                if isinstance(output, controllers.Command):
                    if not controller.closed_loop:
                        raise SimulationError("a controller that modulates the flapping must"
                                              " be closed loop")
                    modulated = True
                    modulation.update(active, _sides(output.flap_amplitude, len(active)),
                                      _sides(output.flap_offset_rad, len(active)))
                    output = output.feathering_rad
                feather[active] = np.clip(_sides(output, len(active)), feather_lo, feather_hi)
            control = np.empty((len(active), k, model.nu))
            if modulated:
                flap, stroke = modulation.commands(active, step, k,
                                                   self._commands.curve(step, k), b.servo)
                control[:, :, b.flap_ctrl] = flap
            else:
                control[:, :, b.flap_ctrl] = self._commands.flap(step, k)[:, None]
                stroke = np.broadcast_to(_UNMODULATED, (len(active), k, 2, 2))
            control[:, :, b.feather_ctrl] = feather[active, None, :]
            warnings_before = warnings.sum()
            out = {"qpos": np.empty((len(active), k, model.nq)),
                   "qvel": np.empty((len(active), k, model.nv)),
                   "qfrc_passive": np.empty((len(active), k, model.nv))}
            if power:
                out["actuator_force"] = np.empty((len(active), k, model.nu))
            failed = {}
            try:
                sim.rollout(k, control=control, record=tuple(out), ids=active, out=out)
            except mjbatch.SimulationError as error:  # the other flights ran to completion
                failed = {int(i): sim.error(int(i)) for i in error.ids}
            warned = np.zeros(len(active), dtype=bool)
            if warnings.sum() != warnings_before:  # a warning ends its flight, so every
                warned = warnings[active].sum(axis=1) > 0  # count here is from this chunk
            ended, chunk_altitude = self._end_flights(raw, active, step, k, out, com0, feather,
                                                      stroke, warned, failed, score, progress_)
            step += k
            state = out["qpos"][~ended, -1]
            if observes_velocity:
                velocity = out["qvel"][~ended, -1]
            altitude = chunk_altitude[~ended, -1]
            active = active[~ended]
            if progress:
                progress(step, nstep)
        raw.steps[active] = nstep
        if sink is None:
            return self._record(raw, com0)
        while raw.base < p.nsample:  # the rest, NaN after the flights' ends
            self._hand_over(raw, sink, com0, min(p.nsample, raw.base + window))
        return self._record(raw, com0, count=0)

    def _hand_over(self, raw: "_Raw", sink: SampleSink, com0: np.ndarray, end: int) -> None:
        """Give the sink samples raw.base ... end - 1, and free their room."""
        count = end - raw.base
        sink.write(self._record(raw, com0, count=count), raw.base)
        raw.shift(count)

    def _observe(self, step: int, flights: np.ndarray, qpos: np.ndarray,
                 altitude: np.ndarray, qvel: np.ndarray | None,
                 progress_: course_.Progress | None = None) -> controllers.Observation:
        """The observation of flights at step; with their qvel, their velocities
        too; with a course's progress, the next point seen from the body."""
        rates = {}
        if progress_ is not None:
            com = self._com(qpos) - self._com0
            seen = _rotate(_conjugate(qpos[:, 3:7]), progress_.target(flights) - com)
            distance = np.linalg.norm(seen, axis=1)
            direction = seen / np.maximum(distance, 1e-12)[:, None]
            rates.update(target_forward=direction[:, 0], target_left=direction[:, 1],
                         target_up=direction[:, 2], target_distance_m=distance)
        if qvel is not None:
            forward, vertical = self._com_velocity_xz(qpos, qvel)
            # the free joint's angular velocity is in the body frame, whose y axis
            # points left: nose up is a negative rotation about it
            rates.update(forward_velocity_m_s=forward, vertical_velocity_m_s=vertical,
                         pitch_rate_rad_s=-qvel[:, 4], roll_rate_rad_s=qvel[:, 3],
                         yaw_rate_rad_s=qvel[:, 5])
        return controllers.Observation(
            time_s=step * self.params.dt_s,
            flight=flights,
            pitch_rad=body_pitch(qpos[:, 3:7]),
            roll_rad=body_roll(qpos[:, 3:7]),
            altitude_m=altitude,
            flap_rad=qpos[:, self.butterfly.flap_qpos[0]],
            flap_right_rad=qpos[:, self.butterfly.flap_qpos[1]],
            flap_state=np.full(len(qpos), self._commands.state(step)),
            **rates)

    def _end_flights(self, raw: "_Raw", active: np.ndarray, step: int, k: int, out: dict,
                     com0: np.ndarray, feather: np.ndarray, stroke: np.ndarray,
                     warned: np.ndarray, failed: dict[int, str], score: StepScore | None,
                     progress_: course_.Progress | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Store this chunk's samples and end the flights that stop in it.

        Flights that go on are stored together; only those that end in this
        chunk are looked at one by one. feather: (n, 2) every flight's feathering
        commands; stroke: (m, k, 2, 2) the flights' flapping amplitude factor and
        offset of each wing after each substep; with out's
        actuator_force, the servos' work is summed too; with a course's progress,
        the flights walk it, and one that passes its last point ends there.

        Returns:
          a bool mask over active of the flights that ended, and the
          centre-of-mass height above the start after each substep, (m, k).
        """
        p = self.params
        ended = np.zeros(len(active), dtype=bool)
        raised = np.zeros(len(active), dtype=bool)
        for i, flight in enumerate(active if failed else ()):
            if int(flight) in failed:  # MuJoCo raised: the state did not advance
                raised[i] = ended[i] = True
                raw.end(flight, step, NUMERICAL, f"MuJoCo error: {failed[int(flight)]}")
        qpos, qvel, force = out["qpos"], out["qvel"], out["qfrc_passive"][..., 0:3]
        with np.errstate(invalid="ignore", over="ignore"):
            com_x, com_z = self._com_xz(qpos)
            altitude = com_z - com0[2]
            high = np.abs(altitude) > p.altitude_limit_m
            # finite and slow enough: checked for the whole chunk first, in detail if not
            speed_cap = p.divergence_speed_m_s / math.sqrt(3)
            if np.isfinite(qpos.sum()) and np.abs(qvel[..., 0:3]).max() < speed_cap:
                finite = np.ones(qpos.shape[:2], dtype=bool)
                bad = np.zeros(qpos.shape[:2], dtype=bool)
            else:
                finite = np.isfinite(qpos).all(axis=-1) & np.isfinite(qvel).all(axis=-1)
                speed2 = np.einsum("mki,mki->mk", qvel[..., 0:3], qvel[..., 0:3])
                bad = ~finite | (speed2 > p.divergence_speed_m_s**2)
            lateral = score is not None and getattr(score, "needs_lateral", False)
            # the whole track, where the course or the score's course tolerance needs it
            track = self._com(qpos) - com0 if progress_ is not None or lateral else None
            terms = None
            if lateral:
                terms = score(com_x - com0[0], altitude, track[..., 1])
            elif score is not None:
                terms = score(com_x - com0[0], altitude)
            if progress_ is not None:
                complete_at = progress_.walk(active, track, step, p.dt_s, commit=False)
            else:
                complete_at = np.full(len(active), k + 1)
            work = (servo_power(self.butterfly.model, out["actuator_force"], qvel) * p.dt_s
                    if raw.work is not None else None)
        stops = (bad.any(axis=1) | high.any(axis=1) | warned | (complete_at <= k)) & ~raised
        counted = np.full(len(active), k)  # steps of the chunk each flight lives
        # substep j of the chunk ends at global step step + j + 1
        sample_at = np.flatnonzero((step + np.arange(1, k + 1)) % self.record_steps == 0)
        samples = (step + sample_at + 1) // self.record_steps
        going = np.flatnonzero(~stops & ~raised)
        if len(going):
            flights = active[going]
            if terms is not None:
                raw.score[flights] += terms[going].sum(axis=1)
            if work is not None:
                raw.work[flights] += work[going].sum(axis=1)
            if len(sample_at):
                rows = np.ix_(going, sample_at)
                raw.store(flights[:, None], samples[None, :], qpos[rows], qvel[rows],
                          force[rows], feather[flights][:, None, :], stroke[rows])
            raw.final_qpos[flights] = qpos[going, -1]
        for i in np.flatnonzero(stops):
            flight = active[i]
            stop, reason, why = k, None, ""
            if warned[i]:  # it stopped stepping at the warning: its records repeat from there
                moved = np.flatnonzero(np.any(qpos[i] != qpos[i, -1], axis=-1))
                stop = int(moved[-1]) + 1 if len(moved) else 0
                reason, why = NUMERICAL, "MuJoCo warning"
            first_bad = np.flatnonzero(bad[i])
            first_high = np.flatnonzero(high[i])
            if len(first_bad) and first_bad[0] <= stop:
                stop, reason = int(first_bad[0]), NUMERICAL
                why = ("non-finite state" if not finite[i, stop]
                       else f"body speed above {p.divergence_speed_m_s} m/s")
            if len(first_high) and first_high[0] < stop:
                stop, reason, why = int(first_high[0]) + 1, ALTITUDE, ""
            if complete_at[i] <= stop:  # passed before any other end: the last point's step
                stop, reason, why = int(complete_at[i]), COMPLETE, ""  # counts, no later one
            counted[i] = stop
            # samples are states that lived: not the one that left the band
            keep = sample_at[sample_at < (stop - 1 if reason == ALTITUDE else stop)]
            if stop > 0 and finite[i, stop - 1]:
                raw.final_qpos[flight] = qpos[i, stop - 1]
            if len(keep):
                raw.store(flight, (step + keep + 1) // self.record_steps, qpos[i, keep],
                          qvel[i, keep], force[i, keep], feather[flight], stroke[i, keep])
            if terms is not None:
                raw.score[flight] += terms[i, :stop].sum()
            if work is not None:
                raw.work[flight] += work[i, :stop].sum(axis=0)
            ended[i] = True
            raw.end(flight, step + stop, reason, why)
        if progress_ is not None:
            progress_.walk(active[~raised], track[~raised], step, p.dt_s, limit=counted[~raised])
        return ended, altitude

    def _record(self, raw: "_Raw", com0: np.ndarray, count: int | None = None
                ) -> FlightRecord:
        """The FlightRecord of raw's first count samples (all without count):
        derived quantities computed once."""
        b, p = self.butterfly, self.params
        count = raw.qpos.shape[1] if count is None else count
        qpos, qvel = raw.qpos[:, :count], raw.qvel[:, :count]
        time = (raw.base + np.arange(count)) * self.record_steps * p.dt_s
        with np.errstate(invalid="ignore"):
            return FlightRecord(
                time_s=time,
                qpos=qpos,
                com_m=self._com(qpos) - com0,
                velocity_m_s=self._com_velocity(qpos, qvel),
                pitch_rad=body_pitch(qpos[..., 3:7]),
                flap_rad=qpos[..., b.flap_qpos],
                feather_rad=qpos[..., b.feather_qpos],
                flap_target_rad=self.curve.angle(time),
                feather_target_rad=raw.feather[:, :count],
                aero_force_n=raw.force[:, :count],
                final_com_m=self._com(raw.final_qpos) - com0,
                final_pitch_rad=body_pitch(raw.final_qpos[..., 3:7]),
                steps=raw.steps, score=raw.score, terminated=raw.terminated,
                failure=raw.failure, dt_s=p.dt_s,
                flap_amplitude=raw.stroke[:, :count, :, 0],
                flap_offset_rad=raw.stroke[:, :count, :, 1],
                flap_centre_rad=sum(self.curve.range_rad) / 2,
                positive_work_j=None if raw.work is None else raw.work[:, 0],
                net_work_j=None if raw.work is None else raw.work[:, 1],
                course_reached_s=None if raw.course is None else raw.course.reached_s,
                course_closest_m=None if raw.course is None else raw.course.closest_m,
                course_points_m=None if raw.course is None else raw.course.points)


def _check_memory(needed: int, n: int, params: FlightParams) -> None:
    """Raise SimulationError if needed bytes of samples exceed the available memory."""
    try:
        with open("/proc/meminfo") as meminfo:
            fields = dict(line.split(":", 1) for line in meminfo)
        available = int(fields["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        available = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    if needed > available:
        raise SimulationError(
            f"flight.duration_s = {params.duration_s:g} s sampled every flight.record_dt_s ="
            f" {params.record_dt_s:g} s is {params.nsample:,} samples per flight:"
            f" {n} flight(s) need {needed / 1e9:,.3g} GB of memory and"
            f" {available / 1e9:,.3g} GB is available; shorten flight.duration_s or raise"
            " flight.record_dt_s (`papilio fly` streams one flight to disk instead)")


class _FlapCommands:
    """The flapping servo commands and flapping state, one per physics step,
    computed from the curve a window of steps at a time (the same numbers as
    computing them all at once, in memory that does not grow with the flight)."""

    def __init__(self, butterfly: ButterflyModel, curve: flapping.FlappingCurve,
                 dt_s: float, nstep: int, window: int = _MAX_CHUNK_STEPS):
        self._butterfly, self._curve, self._dt_s = butterfly, curve, dt_s
        self._nstep, self._window = nstep, window
        self._start, self._command, self._state = 0, np.empty(0), np.empty(0)

    def _cover(self, step: int, k: int) -> None:
        if self._start <= step and step + k <= self._start + len(self._command):
            return
        stop = min(self._nstep, step + max(k, self._window))
        time = np.arange(step, stop) * self._dt_s
        curve = self._curve
        self._angle, self._rate = curve.angle(time), curve.rate(time)
        self._acceleration = curve.acceleration(time)
        self._command = self._butterfly.servo.feedforward(self._angle, self._rate,
                                                          self._acceleration)
        self._state = curve.state(time)
        self._start = step

    def flap(self, step: int, k: int) -> np.ndarray:
        """(k,) commands of steps step ... step + k - 1, rad."""
        self._cover(step, k)
        return self._command[step - self._start:step - self._start + k]

    def curve(self, step: int, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The curve's angle (rad), rate (rad/s) and acceleration (rad/s^2) at
        steps step ... step + k - 1, (k,) each."""
        self._cover(step, k)
        window = slice(step - self._start, step - self._start + k)
        return self._angle[window], self._rate[window], self._acceleration[window]

    def state(self, step: int) -> float:
        """+1 while the wings go up at this step, -1 while they go down."""
        self._cover(step, 1)
        return float(self._state[step - self._start])


_UNMODULATED = np.array([1.0, 0.0])
"""Flapping amplitude factor and offset (rad) of the curve itself."""


def _sides(values, m: int) -> np.ndarray:
    """(m, 2) per-side values (left, right) from a controller's (m,) shared ones or
    (m, 2) per-side ones."""
    values = np.asarray(values, dtype=float)
    return np.broadcast_to(values[:, None] if values.ndim == 1 else values, (m, 2))


def _modulated(angle: np.ndarray, amplitude: np.ndarray, offset: np.ndarray,
               centre: float) -> np.ndarray:
    """The flapping target q_c + a (q - q_c) + d, written as q + (a - 1)(q - q_c) + d
    so that a = 1, d = 0 gives the curve's own bits."""
    return angle + (amplitude - 1.0) * (angle - centre) + offset


class _FlapModulation:
    """Each flight's flapping amplitude factor a and offset d, kept in the joint's
    range and ramped over each control step.

    update() takes the controller's new values as a control step starts; over the
    step they go linearly from the old ones to the new ones, which they reach as
    the next control step starts (a lag of one control step, 1 ms by default), so
    the target angle is continuous and its rate jumps only at control steps. The
    first step ramps from the curve itself (a = 1, d = 0), the start's state.
    Clamping: a and d first to within the rate limits' change per control step
    of their last values (FlightParams.stroke_*_rate_*), then a to [0, a_max],
    a_max the joint's span over the curve's, then d so that the modulated stroke
    q_c + d +- a (q_max - q_min) / 2 fits in the joint (which may move d beyond its
    limit, where a grows);
    the allowed (a, d) form a convex set, so every ramp stays inside it. The
    feed-forward follows the ramp: with a and d linear in time, the target
    q + (a - 1)(q - q_c) + d has the rate a q' + a' (q - q_c) + d' and the
    acceleration a q'' + 2 a' q'.
    """

    def __init__(self, n: int, curve: flapping.FlappingCurve,
                 joint_range_rad: tuple[float, float], control_steps: int, dt_s: float,
                 rate_limits: tuple[float, float] = (math.inf, math.inf)):
        low, high = curve.range_rad
        self.centre = (low + high) / 2
        self._half_stroke = (high - low) / 2
        self._joint = joint_range_rad
        span = joint_range_rad[1] - joint_range_rad[0]
        self._amplitude_max = span / (high - low) if high > low else math.inf
        self._control_steps = control_steps
        self._period_s = control_steps * dt_s
        # the most a and d change in one control step (amplitude factor, rad)
        self._amplitude_step = rate_limits[0] * self._period_s
        self._offset_step = rate_limits[1] * self._period_s
        self._amplitude = np.ones((n, 2, 2))  # flight, side (left, right), from / to
        self._offset = np.zeros((n, 2, 2))

    def update(self, flights: np.ndarray, amplitude: np.ndarray, offset_rad: np.ndarray
               ) -> None:
        """The controller's new (m, 2) amplitude factors and offsets (rad) of
        flights' left and right wings."""
        last_a, last_d = self._amplitude[flights, :, 1], self._offset[flights, :, 1]
        amplitude = np.clip(amplitude, last_a - self._amplitude_step,
                            last_a + self._amplitude_step)
        offset_rad = np.clip(offset_rad, last_d - self._offset_step, last_d + self._offset_step)
        amplitude = np.clip(amplitude, 0.0, self._amplitude_max)
        reach = amplitude * self._half_stroke
        low, high = self._joint
        offset_rad = np.clip(offset_rad, low - self.centre + reach, high - self.centre - reach)
        for values, new in ((self._amplitude, amplitude), (self._offset, offset_rad)):
            values[flights, :, 0] = values[flights, :, 1]
            values[flights, :, 1] = new

    def commands(self, flights: np.ndarray, step: int, k: int,
                 curve: tuple[np.ndarray, np.ndarray, np.ndarray], servo: ServoParams
                 ) -> tuple[np.ndarray, np.ndarray]:
        """The servo commands of steps step ... step + k - 1 (within one control step).

        Args:
          curve: the curve's angle, rate and acceleration at those steps, (k,) each.

        Returns:
          (m, k, 2) flapping servo commands of the left and right wing, rad, and
          (m, k, 2, 2) each wing's amplitude factor and offset after each step
          (at steps step + 1 ... step + k).
        """
        angle, rate, acceleration = (c[:, None] for c in curve)  # (k, 1): against the sides
        ramp = ((step % self._control_steps + np.arange(k + 1)) / self._control_steps)[:, None]
        a0, a1 = self._amplitude[flights, None, :, 0], self._amplitude[flights, None, :, 1]
        d0, d1 = self._offset[flights, None, :, 0], self._offset[flights, None, :, 1]
        amplitude, offset = a0 + (a1 - a0) * ramp, d0 + (d1 - d0) * ramp
        amplitude_rate, offset_rate = (a1 - a0) / self._period_s, (d1 - d0) / self._period_s
        a = amplitude[:, :k]
        target = _modulated(angle, a, offset[:, :k], self.centre)
        target_rate = (rate + (a - 1.0) * rate + amplitude_rate * (angle - self.centre)
                       + offset_rate)
        target_acceleration = acceleration + (a - 1.0) * acceleration + 2 * amplitude_rate * rate
        command = servo.feedforward(target, target_rate, target_acceleration)
        return command, np.stack([amplitude[:, 1:], offset[:, 1:]], axis=-1)


class _Raw:
    """Samples as the batch gives them (state vectors), NaN where a flight is over.

    It holds a window of samples base ... base + window - 1; store() takes
    global sample indices.
    """

    def __init__(self, n: int, window: int, nq: int, nv: int, power: bool = False):
        self.base = 0
        self.qpos = np.full((n, window, nq), np.nan)
        self.qvel = np.full((n, window, nv), np.nan)
        self.force = np.full((n, window, 3), np.nan)
        self.feather = np.full((n, window, 2), np.nan)  # left, right
        self.stroke = np.full((n, window, 2, 2), np.nan)  # side; amplitude factor, offset
        self.final_qpos = np.full((n, nq), np.nan)
        self.steps = np.zeros(n, dtype=np.int64)
        self.score = np.zeros(n)
        self.work = np.zeros((n, 2)) if power else None  # positive, net, J
        self.terminated = [TIME] * n
        self.failure = [""] * n
        self.course: course_.Progress | None = None  # the flights' progress on a course

    def store(self, flights, samples, qpos, qvel, force, feather, stroke) -> None:
        samples = samples - self.base
        self.qpos[flights, samples] = qpos
        self.qvel[flights, samples] = qvel
        self.force[flights, samples] = force
        self.feather[flights, samples] = feather
        self.stroke[flights, samples] = stroke

    def shift(self, count: int) -> None:
        """Drop the first count (> 0) samples of the window; the window moves on."""
        for array in (self.qpos, self.qvel, self.force, self.feather, self.stroke):
            array[:, :-count] = array[:, count:].copy()
            array[:, -count:] = np.nan
        self.base += count

    def end(self, flight: int, steps: int, reason: str, why: str) -> None:
        self.steps[flight] = steps
        self.terminated[flight] = reason
        self.failure[flight] = why
