"""Numbers from flights: summaries, and the mean lift of a flapping curve."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from papilio.flight.record import FlightRecord
from papilio.physics import aero, flapping, model


class SampleStats:
    """The figures of one flight that come from its samples, gathered block by
    block (a SampleSink), so that no flight needs its samples kept."""

    def __init__(self, flight: int = 0):
        self.flight = flight
        self.min_z_m, self.max_z_m = math.inf, -math.inf
        self.max_tracking_rad = 0.0
        self.initial_pitch_rad = math.nan
        self.pitch_sum_rad, self.samples = 0.0, 0
        self.min_pitch_rad, self.max_pitch_rad = math.inf, -math.inf

    def write(self, block: FlightRecord, first_sample: int) -> None:
        valid = np.isfinite(block.com_m[self.flight, :, 0])
        if first_sample == 0 and valid.size:
            self.initial_pitch_rad = float(block.pitch_rad[self.flight, 0])
        if not valid.any():
            return
        z = block.com_m[self.flight, valid, 2]
        self.min_z_m = min(self.min_z_m, float(z.min()))
        self.max_z_m = max(self.max_z_m, float(z.max()))
        # the left wing, against its target as the controller set it
        target = block.flight_flap_target_rad[self.flight, valid, 0]
        tracking = block.flap_rad[self.flight, valid, 0] - target
        self.max_tracking_rad = max(self.max_tracking_rad, float(np.abs(tracking).max()))
        pitch = block.pitch_rad[self.flight, valid]
        self.pitch_sum_rad += float(pitch.sum())
        self.samples += pitch.size
        self.min_pitch_rad = min(self.min_pitch_rad, float(pitch.min()))
        self.max_pitch_rad = max(self.max_pitch_rad, float(pitch.max()))

    def pitch_figures(self) -> dict:
        """Mean, lowest and highest body pitch over the samples, deg."""
        return {"mean_pitch_deg": math.degrees(self.pitch_sum_rad / self.samples),
                "min_pitch_deg": math.degrees(self.min_pitch_rad),
                "max_pitch_deg": math.degrees(self.max_pitch_rad)}

    @classmethod
    def of(cls, record: FlightRecord, flight: int = 0) -> "SampleStats":
        """The stats of a record that holds all its samples."""
        stats = cls(flight)
        stats.write(record, 0)
        return stats


def flight_summary(record: FlightRecord, flight: int = 0,
                   stats: SampleStats | None = None) -> dict:
    """The figures of one flight (SI units, angles in degrees), JSON-ready.

    x is forward and z up, both relative to the start; pitch is nose up.
    stats: the flight's sample figures, gathered while it flew; by default
    they come from the record's own samples.
    """
    stats = stats or SampleStats.of(record, flight)
    sim_time = float(record.sim_time_s[flight])
    final = record.final_com_m[flight]
    return {
        "sim_time_s": sim_time,
        "steps": int(record.steps[flight]),
        "terminated": record.terminated[flight],
        "failure": record.failure[flight],
        "final_x_m": float(final[0]),
        "final_y_m": float(final[1]),
        "final_z_m": float(final[2]),
        "min_z_m": float(min(stats.min_z_m, final[2])),
        "max_z_m": float(max(stats.max_z_m, final[2])),
        "initial_pitch_deg": math.degrees(stats.initial_pitch_rad),
        "final_pitch_deg": math.degrees(float(record.final_pitch_rad[flight])),
        "mean_forward_speed_mps": float(final[0]) / sim_time if sim_time > 0 else 0.0,
        "max_flap_tracking_error_deg": math.degrees(stats.max_tracking_rad),
    }


def held_body_lift(butterfly: model.ButterflyModel, curve: flapping.FlappingCurve,
                   periods: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Vertical aerodynamic force with the body held still, over the last period.

    The butterfly's body is welded in place (its free joint removed), the
    wings follow the curve with feathering 0 for ``periods`` wingbeats, and the
    total vertical force of every panel is read each step of the last one.

    Returns:
      time_s (T,) within the last period, from its start, and force_n (T,).
    """
    spec = butterfly.spec.copy()
    spec.delete(spec.joint("root"))
    aero.hold_off(spec)
    held = spec.compile()
    data = mujoco.MjData(held)
    dt = held.opt.timestep
    nstep = round(periods * curve.period_s / dt)
    last = round(curve.period_s / dt)
    time = np.arange(nstep) * dt
    command = butterfly.servo.feedforward(curve.angle(time), curve.rate(time),
                                          curve.acceleration(time))
    flap_qpos = [held.joint(j).qposadr[0] for j in model.FLAP_JOINTS]
    flap_dof = [held.joint(j).dofadr[0] for j in model.FLAP_JOINTS]
    flap_ctrl = [held.actuator(j).id for j in model.FLAP_JOINTS]
    data.qpos[flap_qpos] = curve.angle(0.0)
    data.qvel[flap_dof] = curve.rate(0.0)
    force = np.zeros(last)
    for step in range(nstep):
        data.ctrl[flap_ctrl] = command[step]
        mujoco.mj_step(held, data)
        if step >= nstep - last:
            force[step - (nstep - last)] = aero.panel_forces(held, data).force[:, 2].sum()
    return np.arange(last) * dt, force


def weight_n(butterfly: model.ButterflyModel) -> float:
    """The butterfly's weight, N."""
    return butterfly.butterfly.total_mass_kg * model.GRAVITY_M_S2


def free_fall_departure(m: mujoco.MjModel, qpos: np.ndarray, interval_s: float) -> float:
    """The mean vertical acceleration of the whole butterfly's centre of mass
    (body and wings) over g, plus 1: 0 for free fall, negative where it falls
    faster. Fitted as z0 + v0 t + a t^2 / 2 to the states qpos (S, nq), one every
    interval_s; NaN if any state is not finite."""
    if not np.isfinite(qpos).all():
        return math.nan
    data = mujoco.MjData(m)
    root = m.body(model.BODY).id  # the free body: its subtree is the whole butterfly
    height = np.empty(len(qpos))
    for i, row in enumerate(qpos):
        data.qpos[:] = row
        mujoco.mj_kinematics(m, data)
        mujoco.mj_comPos(m, data)
        height[i] = data.subtree_com[root, 2]
    time = np.arange(len(qpos)) * interval_s
    fit = np.linalg.lstsq(np.column_stack([np.ones_like(time), time, 0.5 * time**2]), height,
                          rcond=None)[0]
    return float((fit[2] + model.GRAVITY_M_S2) / model.GRAVITY_M_S2)
