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

A controller may also modulate each flight's flapping (signals.Command):
the flight's servo then follows its own curve q_c + a (q(t) - q_c) + d, the
offset d and amplitude factor a ramped linearly over each control step from
their old values to the new ones, with the feed-forward of the ramped curve
(FlapModulation); its feathering commands are held over each control step or
ramped across it (FlightParams.command_shape). On request a flight also sums the
mechanical work of its hinge servos (servo_power) and its power budget
(papilio.flight.budget).
"""

from __future__ import annotations

import math
from typing import Callable

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from papilio.control import controllers, signals
from papilio.flight import course as course_
from papilio.flight import kinematics, observation
from papilio.flight.budget import RECORD as budget_record, BudgetSums, beat_steps
from papilio.flight.endings import FlightEnds
from papilio.flight.params import FlightParams, SimulationError, StepScore
from papilio.flight.record import FlightRecord, SampleSink
from papilio.flight.samples import SampleBuffer, check_memory
from papilio.flight.stroke import (MAX_CHUNK_STEPS, UNMODULATED, FlapCommands, FlapModulation,
                                   feathering_commands, sides)
from papilio.physics import engine_timer, flapping
from papilio.physics.model import ButterflyModel

_OPEN_LOOP_CHUNK_S = 1.0
"""Physics time per rollout call when the controller is open loop, s."""
_WINDOW_SAMPLES = 1000
"""Samples held between hand-overs to a sink, beyond those of one rollout call."""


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
        self.centre_of_mass = kinematics.CentreOfMass(model.body(butterfly.body_id).ipos)
        """The body's centre of mass from the free joint's state."""
        self._ends = FlightEnds(params, self.record_steps, self.centre_of_mass, model)
        self._qpos0 = self.initial_qpos()
        self._com0 = self.com(self._qpos0)  # the start's centre of mass, world, m
        self._qvel0 = self.initial_qvel()
        self._commands = FlapCommands(butterfly, curve, params.dt_s, params.nstep)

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

    def com(self, qpos: np.ndarray) -> np.ndarray:
        """(..., 3) the body's centre of mass, world frame, m."""
        return self.centre_of_mass.position(qpos)

    def com_velocity_xz(self, qpos: np.ndarray, qvel: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
        """x and z of the centre of mass's velocity of m flights, (m,) each, m/s."""
        return self.centre_of_mass.velocity_xz(qpos, qvel)

    @engine_timer.untimed
    def run(self, n: int, controller: controllers.Controller | None = None,
            progress: Callable[[int, int], None] | None = None,
            score: StepScore | None = None, sink: SampleSink | None = None,
            power: bool = False, course_points: np.ndarray | None = None,
            start_velocity_m_s: np.ndarray | None = None, budget: bool = False
            ) -> FlightRecord:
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
          budget: also sum each flight's power budget over its whole wingbeats
            after params.steady_after_s (record.power_budget; papilio.flight.budget).

        Raises:
          SimulationError: the samples kept in memory would not fit in it, or a
            controller that is not closed loop modulates the flapping.
        """
        controller = controller or controllers.ZeroFeathering()
        p, b, model = self.params, self.butterfly, self.butterfly.model
        nstep = p.nstep
        chunk = self._chunk_steps(controller)
        if sink is None:
            check_memory(n * p.sample_bytes(model.nq, model.nv), n, p)
        if course_points is not None and self.course is None:
            raise SimulationError("course_points need Flights with a course (its radius)")
        sim, qvel0 = self._start_batch(n, start_velocity_m_s)
        window = p.nsample if sink is None else min(
            p.nsample, chunk // self.record_steps + 2 + _WINDOW_SAMPLES)
        raw = self._start_samples(sim, n, qvel0, window, power, budget, course_points)
        progress_ = raw.course
        com0 = self._com0
        active = np.arange(n)
        feather = np.zeros((n, 2))  # left, right
        feather_start = np.zeros((n, 2))  # the commands before the latest (command_shape)
        commanded = 0  # the step of the latest commands
        abdomen = np.zeros(n)  # the abdomen's target, where there is one
        modulation = FlapModulation(n, self.curve, b.butterfly.flap_range_rad,
                                    self.control_steps, p.dt_s,
                                    (p.stroke_amplitude_rate_per_s, p.stroke_offset_rate_rad_s))
        modulated = False  # whether the controller has sent a Command
        observes_velocity = getattr(controller, "observes_velocity", False)
        state = np.broadcast_to(self._qpos0, (n, model.nq))  # qpos of the active flights
        # and their qvel, for a controller that observes velocities
        velocity = qvel0 if observes_velocity else None
        altitude = np.zeros(n)  # their centre-of-mass height above the start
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
                feather_start[active], commanded = feather[active], step
                modulated |= self._take_output(controller, output, active, feather, modulation,
                                               abdomen)
            control, stroke = self._chunk_controls(active, step, k, feather_start, feather,
                                                   step - commanded, modulation, modulated,
                                                   abdomen)
            out, warned, failed = self._roll_out(sim, active, k, control, power, budget)
            ended, chunk_altitude = self._ends(raw, active, step, k, out, com0, feather,
                                                      stroke, warned, failed, score, progress_)
            step += k
            state = out["qpos"][~ended, -1]
            if observes_velocity:
                velocity = out["qvel"][~ended, -1]
            altitude = chunk_altitude[~ended, -1]
            active = active[~ended]
            if progress:
                progress(step, nstep)
        return self._finish(raw, sink, active, window)

    def _start_samples(self, sim: mjbatch.Batch, n: int, qvel0: np.ndarray, window: int,
                       power: bool, budget: bool, course_points: np.ndarray | None
                       ) -> SampleBuffer:
        """The flights' sample buffer of window samples, holding their start, with their
        course's progress (course_points, else the Flights' course) and, with budget,
        their power budget's sums."""
        p, model = self.params, self.butterfly.model
        raw = SampleBuffer(n, window, model.nq, model.nv, power)
        raw.course = (course_.Progress(n, self.course, course_points)
                      if self.course is not None else None)
        if budget:
            raw.budget = BudgetSums(model, n, qvel0, beat_steps(
                self.curve.period_s, p.dt_s, p.steady_after_s, p.nstep), p.dt_s)
        raw.store(np.arange(n), 0, self._qpos0, qvel0,
                  sim.bind("qfrc_passive")[:, 0:3], 0.0, UNMODULATED)
        raw.final_qpos[:] = self._qpos0
        return raw

    def _finish(self, raw: SampleBuffer, sink: SampleSink | None, active: np.ndarray,
                window: int) -> FlightRecord:
        """The record, once the flights still active have flown their whole time: all
        their samples, or, with a sink, the rest handed over (NaN after each one's end)."""
        nstep, nsample = self.params.nstep, self.params.nsample
        raw.steps[active] = nstep
        if raw.budget is not None:
            raw.budget.finish(active, nstep, raw.final_qpos[active])
        if sink is None:
            return self._record(raw, self._com0)
        while raw.base < nsample:
            self._hand_over(raw, sink, self._com0, min(nsample, raw.base + window))
        return self._record(raw, self._com0, count=0)

    def _chunk_steps(self, controller: controllers.Controller) -> int:
        """Physics steps per rollout call: a control step, or for an open-loop
        controller about _OPEN_LOOP_CHUNK_S of whole samples; at most MAX_CHUNK_STEPS."""
        chunk = self.control_steps
        if not controller.closed_loop:
            chunk = max(chunk, self.record_steps * max(1, round(
                _OPEN_LOOP_CHUNK_S / self.params.record_dt_s)))
        return min(chunk, MAX_CHUNK_STEPS)

    def _start_batch(self, n: int, start_velocity_m_s: np.ndarray | None
                     ) -> tuple[mjbatch.Batch, np.ndarray]:
        """A Batch of n flights at the start pose, and their initial qvel."""
        sim = mjbatch.Batch(self.butterfly.model, nsim=n, nthread=self.nthread)
        sim.reset()
        qvel0 = self.start_qvel(n, start_velocity_m_s)
        sim.bind("qpos")[:] = self._qpos0
        sim.bind("qvel")[:] = qvel0
        sim.forward()
        return sim, qvel0

    def _take_output(self, controller: controllers.Controller, output, active: np.ndarray,
                     feather: np.ndarray, modulation: FlapModulation,
                     abdomen: np.ndarray) -> bool:
        """Store a controller's output for the active flights: their feathering
        (clipped to its range) and, from a Command, the flapping modulation and
        the abdomen's target (clipped to its range). Returns whether the output
        modulated the flapping."""
        modulates = isinstance(output, signals.Command)
        if modulates:
            if not controller.closed_loop:
                raise SimulationError("a controller that modulates the flapping must"
                                      " be closed loop")
            modulation.update(active, sides(output.flap_amplitude, len(active)),
                              sides(output.flap_offset_rad, len(active)))
            if output.abdomen_rad is not None:
                if self.butterfly.abdomen_ctrl is None:
                    raise SimulationError("the controller moves the abdomen, but the"
                                          " butterfly has none (butterfly.abdomen_mass_kg)")
                low, high = self.butterfly.butterfly.abdomen_range_rad
                abdomen[active] = np.clip(output.abdomen_rad, low, high)
            output = output.feathering_rad
        feather_lo, feather_hi = self.butterfly.butterfly.feather_range_rad
        feather[active] = np.clip(sides(output, len(active)), feather_lo, feather_hi)
        return modulates

    def _chunk_controls(self, active: np.ndarray, step: int, k: int,
                        feather_start: np.ndarray, feather: np.ndarray, since: int,
                        modulation: FlapModulation, modulated: bool, abdomen: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
        """The servo commands of the active flights' next k steps, (m, k, nu), and
        their stroke modulation after each, (m, k, 2, 2); the feathering goes from
        feather_start to feather, commanded since steps ago, as params.command_shape
        says."""
        b = self.butterfly
        control = np.empty((len(active), k, b.model.nu))
        if b.abdomen_ctrl is not None:
            control[:, :, b.abdomen_ctrl] = abdomen[active, None]
        if modulated:
            flap, stroke = modulation.commands(active, step, k,
                                               self._commands.curve(step, k), b.servo)
            control[:, :, b.flap_ctrl] = flap
        else:
            control[:, :, b.flap_ctrl] = self._commands.flap(step, k)[:, None]
            stroke = np.broadcast_to(UNMODULATED, (len(active), k, 2, 2))
        control[:, :, b.feather_ctrl] = feathering_commands(
            feather_start[active], feather[active], since, k, self.control_steps,
            self.params.dt_s, b.servo, self.params.command_shape)
        return control, stroke

    def _roll_out(self, sim: mjbatch.Batch, active: np.ndarray, k: int, control: np.ndarray,
                  power: bool, budget: bool = False) -> tuple[dict, np.ndarray, dict[int, str]]:
        """k steps of the active flights: their recorded states (with power, the
        servos' forces; with budget, the fields the power budget reads), which of
        them MuJoCo warned of in these steps, and the errors of those it stopped."""
        model = self.butterfly.model
        warnings = sim.warning[:, :, 1]
        warnings_before = warnings.sum()
        out = {"qpos": np.empty((len(active), k, model.nq)),
               "qvel": np.empty((len(active), k, model.nv)),
               "qfrc_passive": np.empty((len(active), k, model.nv))}
        if power:
            out["actuator_force"] = np.empty((len(active), k, model.nu))
        for name in budget_record if budget else ():
            if name not in out:
                out[name] = np.empty((len(active), k, *sim.bind(name).shape[1:]))
        failed = {}
        try:
            sim.rollout(k, control=control, record=tuple(out), ids=active, out=out)
        except mjbatch.SimulationError as error:  # the other flights ran to completion
            failed = {int(i): sim.error(int(i)) for i in error.ids}
        warned = np.zeros(len(active), dtype=bool)
        if warnings.sum() != warnings_before:  # a warning ends its flight, so every
            warned = warnings[active].sum(axis=1) > 0  # count here is from this chunk
        return out, warned, failed

    def _hand_over(self, raw: "SampleBuffer", sink: SampleSink, com0: np.ndarray, end: int) -> None:
        """Give the sink samples raw.base ... end - 1, and free their room."""
        count = end - raw.base
        sink.write(self._record(raw, com0, count=count), raw.base)
        raw.shift(count)

    def _observe(self, step: int, flights: np.ndarray, qpos: np.ndarray,
                 altitude: np.ndarray, qvel: np.ndarray | None,
                 progress_: course_.Progress | None = None) -> signals.Observation:
        """The observation of flights at step; with their qvel, their velocities
        too; with a course's progress, the next point seen from the body."""
        return observation.observe(
            self.butterfly, qpos, time_s=step * self.params.dt_s, flights=flights,
            altitude_m=altitude, flap_state=np.full(len(qpos), self._commands.state(step)),
            qvel=qvel, velocity_xz=None if qvel is None else self.com_velocity_xz(qpos, qvel),
            com_m=None if progress_ is None else self.com(qpos) - self._com0,
            target_m=None if progress_ is None else progress_.target(
                flights, step * self.params.dt_s))

    def _record(self, raw: "SampleBuffer", com0: np.ndarray, count: int | None = None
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
                com_m=self.com(qpos) - com0,
                velocity_m_s=self.centre_of_mass.velocity(qpos, qvel),
                pitch_rad=kinematics.body_pitch(qpos[..., 3:7]),
                flap_rad=qpos[..., b.flap_qpos],
                feather_rad=qpos[..., b.feather_qpos],
                flap_target_rad=self.curve.angle(time),
                feather_target_rad=raw.feather[:, :count],
                aero_force_n=raw.force[:, :count],
                final_com_m=self.com(raw.final_qpos) - com0,
                final_pitch_rad=kinematics.body_pitch(raw.final_qpos[..., 3:7]),
                steps=raw.steps, score=raw.score, terminated=raw.terminated,
                failure=raw.failure, dt_s=p.dt_s,
                flap_amplitude=raw.stroke[:, :count, :, 0],
                flap_offset_rad=raw.stroke[:, :count, :, 1],
                flap_centre_rad=sum(self.curve.range_rad) / 2,
                power_budget=None if raw.budget is None else raw.budget.budget(),
                positive_work_j=None if raw.work is None else raw.work[:, 0],
                net_work_j=None if raw.work is None else raw.work[:, 1],
                course_reached_s=None if raw.course is None else raw.course.reached_s,
                course_closest_m=None if raw.course is None else raw.course.closest_m,
                course_points_m=None if raw.course is None else raw.course.points)
