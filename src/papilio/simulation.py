"""Flights in batch: n flights of one butterfly on threads with mujoco.Batch.

Each control step the controller is called once for all running flights; the
physics steps in between run in C (``Batch.rollout``) with the flapping servo
commands precomputed from the flapping curve. A flight stops on its own when
its altitude leaves the band of Ooe et al. (|z - z0| > 0.5 m), when its time
is up, or on numerical failure (non-finite state, divergence, a MuJoCo
warning or error). Results are bit-identical at any thread count.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from papilio import controllers, flapping
from papilio.model import ButterflyModel

# termination reasons
TIME = "time"
ALTITUDE = "altitude"
NUMERICAL = "numerical_failure"

_OPEN_LOOP_CHUNK_S = 1.0
"""Physics time per rollout call when the controller is open loop, s."""


class SimulationError(ValueError):
    """A flight parameter is invalid; the message names it."""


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
        if self.dt_s > 0.01:
            raise SimulationError(f"flight.dt_s must be in (0, 0.01] s, got {self.dt_s}")
        self.steps(self.control_dt_s, "control_dt_s")
        self.steps(self.record_dt_s, "record_dt_s")
        if abs(self.initial_pitch_rad) >= math.pi / 2:
            raise SimulationError("flight.initial_pitch must be within (-90, 90) deg")
        if len(self.initial_velocity_m_s) != 3:
            raise SimulationError("flight.initial_velocity_m_s must be 3 numbers")

    @property
    def nstep(self) -> int:
        return max(1, round(self.duration_s / self.dt_s))


@dataclasses.dataclass
class FlightRecord:
    """The recorded flights: n flights, samples every record_dt_s.

    Sample 0 is the start; a flight's samples after its end are NaN.
    Positions are relative to the start, world frame: x forward, z up.
    """

    time_s: np.ndarray
    """(S,) sample times, s."""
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
    """(n, S) the controller's feathering command, rad."""
    aero_force_n: np.ndarray
    """(n, S, 3) total aerodynamic force on the butterfly, world frame, N."""
    final_com_m: np.ndarray
    """(n, 3) body centre of mass at the flight's last step, relative to its start, m."""
    final_pitch_rad: np.ndarray
    """(n,) body pitch at the flight's last step, rad."""
    steps: np.ndarray
    """(n,) physics steps each flight ran."""
    terminated: list[str]
    """Why each flight ended: 'time', 'altitude' or 'numerical_failure'."""
    failure: list[str]
    """For numerical failures, what failed; '' otherwise."""
    dt_s: float

    @property
    def nflight(self) -> int:
        return len(self.steps)

    @property
    def sim_time_s(self) -> np.ndarray:
        return self.steps * self.dt_s

    def last(self, flight: int) -> int:
        """Index of the flight's last valid sample."""
        valid = np.flatnonzero(np.isfinite(self.com_m[flight, :, 0]))
        return int(valid[-1])


def body_pitch(quat: np.ndarray) -> np.ndarray:
    """Nose-up pitch of bodies with orientation quat (..., 4) (w, x, y, z): the
    elevation of the body's x axis above the horizontal, rad."""
    w, x, y, z = np.moveaxis(quat, -1, 0)
    nose = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=-1)
    return np.arctan2(nose[..., 2], np.hypot(nose[..., 0], nose[..., 1]))


def _rotate(quat: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """Rotate vectors (3,) or (..., 3) by unit quaternions quat (..., 4) (w, x, y, z)."""
    w = quat[..., :1]
    u = quat[..., 1:]
    t = 2 * np.cross(u, vector)
    return vector + w * t + np.cross(u, t)


class Flights:
    """Runs batches of flights of one butterfly model.

    Args:
      butterfly: the compiled model; its timestep must equal params.dt_s.
      curve: the flapping curve both wings follow.
      params: how each flight runs.
      nthread: Batch threads including the caller's (0: one per CPU).
    """

    def __init__(self, butterfly: ButterflyModel, curve: flapping.FlappingCurve,
                 params: FlightParams, nthread: int = 0):
        params.validate()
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
        self.control_steps = params.steps(params.control_dt_s, "control_dt_s")
        self.record_steps = params.steps(params.record_dt_s, "record_dt_s")
        body = model.body(butterfly.body_id)
        self._body_ipos = body.ipos.copy()
        self._qpos0 = self.initial_qpos()
        self._qvel0 = self.initial_qvel()
        # servo commands for the flapping joints, one per physics step
        time = np.arange(params.nstep) * params.dt_s
        self._flap_command = butterfly.servo.feedforward(
            curve.angle(time), curve.rate(time), curve.acceleration(time))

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

    def _com(self, qpos: np.ndarray) -> np.ndarray:
        return qpos[..., 0:3] + _rotate(qpos[..., 3:7], self._body_ipos)

    def _com_velocity(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        # free joint: linear velocity of the frame origin (world), angular in
        # the body frame; the com moves with v + w x (R ipos)
        arm = _rotate(qpos[..., 3:7], self._body_ipos)
        omega = _rotate(qpos[..., 3:7], qvel[..., 3:6])
        return qvel[..., 0:3] + np.cross(omega, arm)

    def run(self, n: int, controller: controllers.Controller | None = None,
            progress: Callable[[int, int], None] | None = None) -> FlightRecord:
        """Run n flights from the same start; returns their record.

        Args:
          n: number of flights (the controller tells them apart).
          controller: the feathering controller; None holds feathering at 0.
          progress: called as progress(steps_done, steps_total) after each chunk.
        """
        controller = controller or controllers.ZeroFeathering()
        p, b, model = self.params, self.butterfly, self.butterfly.model
        nstep = p.nstep
        chunk = self.control_steps
        if not controller.closed_loop:
            chunk = max(chunk, self.record_steps * max(1, round(
                _OPEN_LOOP_CHUNK_S / p.record_dt_s)))
        nsample = nstep // self.record_steps + 1
        feather_lo, feather_hi = b.butterfly.feather_range_rad

        sim = mjbatch.Batch(model, nsim=n, nthread=self.nthread)
        sim.reset()
        sim.bind("qpos")[:] = self._qpos0
        sim.bind("qvel")[:] = self._qvel0
        sim.forward()

        record = FlightRecord(
            time_s=np.arange(nsample) * self.record_steps * p.dt_s,
            com_m=np.full((n, nsample, 3), np.nan),
            velocity_m_s=np.full((n, nsample, 3), np.nan),
            pitch_rad=np.full((n, nsample), np.nan),
            flap_rad=np.full((n, nsample, 2), np.nan),
            feather_rad=np.full((n, nsample, 2), np.nan),
            flap_target_rad=self.curve.angle(np.arange(nsample) * self.record_steps * p.dt_s),
            feather_target_rad=np.full((n, nsample), np.nan),
            aero_force_n=np.full((n, nsample, 3), np.nan),
            final_com_m=np.zeros((n, 3)), final_pitch_rad=np.full(n, p.initial_pitch_rad),
            steps=np.zeros(n, dtype=np.int64),
            terminated=[TIME] * n, failure=[""] * n, dt_s=p.dt_s)
        com0 = self._com(self._qpos0)
        qpos0 = np.broadcast_to(self._qpos0, (n, model.nq))
        qvel0 = np.broadcast_to(self._qvel0, (n, model.nv))
        self._store(record, np.arange(n), 0, qpos0, qvel0, com0, np.zeros(n),
                    np.zeros((n, 3)))

        active = np.arange(n)
        feather = np.zeros(n)
        ctrl = np.zeros((n, chunk, model.nu))
        step = 0
        while step < nstep and len(active):
            k = min(chunk, nstep - step)
            qpos = sim.bind("qpos")[active]
            if controller.closed_loop or step == 0:
                feather[active] = np.clip(controller(self._observe(
                    step * p.dt_s, qpos, com0)), feather_lo, feather_hi)
            control = ctrl[:len(active), :k]
            control[:, :, b.flap_ctrl] = self._flap_command[step:step + k, None]
            control[:, :, b.feather_ctrl] = feather[active, None, None]
            warnings_before = sim.warning[active, :, 1].sum(axis=1)
            failed_error = {}
            try:
                out = sim.rollout(k, control=control, record=("qpos", "qvel", "qfrc_passive"),
                                  ids=active)
            except mjbatch.SimulationError as error:
                for sim_id in error.ids:
                    failed_error[int(sim_id)] = sim.error(int(sim_id))
                out = None
            warned = sim.warning[active, :, 1].sum(axis=1) > warnings_before
            ended = self._end_flights(record, active, step, k, out, com0, feather, warned,
                                      failed_error)
            step += k
            active = active[~ended]
            if progress:
                progress(step, nstep)
        record.steps[active] = nstep
        return record

    def _observe(self, time_s: float, qpos: np.ndarray, com0: np.ndarray
                 ) -> controllers.Observation:
        n = len(qpos)
        return controllers.Observation(
            time_s=time_s,
            pitch_rad=body_pitch(qpos[:, 3:7]),
            altitude_m=self._com(qpos)[:, 2] - com0[2],
            flap_rad=qpos[:, self.butterfly.flap_qpos[0]],
            flap_state=np.full(n, float(self.curve.state(time_s))))

    def _store(self, record: FlightRecord, flights: np.ndarray, sample: int | np.ndarray,
               qpos: np.ndarray, qvel: np.ndarray, com0: np.ndarray,
               feather: np.ndarray, force: np.ndarray) -> None:
        b = self.butterfly
        record.com_m[flights, sample] = self._com(qpos) - com0
        record.velocity_m_s[flights, sample] = self._com_velocity(qpos, qvel)
        record.pitch_rad[flights, sample] = body_pitch(qpos[..., 3:7])
        record.flap_rad[flights, sample] = qpos[..., b.flap_qpos]
        record.feather_rad[flights, sample] = qpos[..., b.feather_qpos]
        record.feather_target_rad[flights, sample] = feather
        record.aero_force_n[flights, sample] = force

    def _store_final(self, record: FlightRecord, flights, qpos: np.ndarray,
                     com0: np.ndarray) -> None:
        record.final_com_m[flights] = self._com(qpos) - com0
        record.final_pitch_rad[flights] = body_pitch(qpos[..., 3:7])

    def _end_flights(self, record: FlightRecord, active: np.ndarray, step: int, k: int,
                     out: dict | None, com0: np.ndarray, feather: np.ndarray,
                     warned: np.ndarray, failed_error: dict[int, str]) -> np.ndarray:
        """Store this chunk's samples and end the flights that stop in it.

        Flights that go on are stored together; only those that end in this
        chunk are looked at one by one. Returns a bool mask over active of the
        flights that ended.
        """
        p = self.params
        ended = np.zeros(len(active), dtype=bool)
        if out is None:  # MuJoCo raised: the failed flights end, the others rerun
            for i, flight in enumerate(active):
                if int(flight) in failed_error:
                    ended[i] = True
                    record.steps[flight] = step
                    record.terminated[flight] = NUMERICAL
                    record.failure[flight] = f"MuJoCo error: {failed_error[int(flight)]}"
            return ended
        qpos, qvel, force = out["qpos"], out["qvel"], out["qfrc_passive"][..., 0:3]
        finite = np.all(np.isfinite(qpos), axis=-1) & np.all(np.isfinite(qvel), axis=-1)
        bad = ~finite | (np.linalg.norm(qvel[..., 0:3], axis=-1) > p.divergence_speed_m_s)
        with np.errstate(invalid="ignore"):
            high = np.abs(self._com(qpos)[..., 2] - com0[2]) > p.altitude_limit_m
        stops = bad.any(axis=1) | high.any(axis=1) | warned
        # substep j of the chunk ends at global step step + j + 1
        sample_at = np.flatnonzero((step + np.arange(1, k + 1)) % self.record_steps == 0)
        samples = (step + sample_at + 1) // self.record_steps
        going = np.flatnonzero(~stops)
        if len(going) and len(sample_at):
            rows = np.ix_(going, sample_at)
            self._store(record, active[going][:, None], samples[None, :], qpos[rows],
                        qvel[rows], com0, feather[active[going]][:, None], force[rows])
        self._store_final(record, active[going], qpos[going, -1], com0)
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
            keep = sample_at[sample_at < stop]
            if stop > 0 and finite[i, stop - 1]:
                self._store_final(record, flight, qpos[i, stop - 1], com0)
            if len(keep):
                self._store(record, np.full(len(keep), flight),
                            (step + keep + 1) // self.record_steps, qpos[i, keep],
                            qvel[i, keep], com0, feather[flight], force[i, keep])
            ended[i] = True
            record.steps[flight] = step + stop
            record.terminated[flight] = reason
            record.failure[flight] = why
        return ended
