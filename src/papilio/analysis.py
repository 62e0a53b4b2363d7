"""Numbers from flights: summaries, and the mean lift of a flapping curve."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from papilio import aero, flapping, model
from papilio.simulation import FlightRecord


def flight_summary(record: FlightRecord, flight: int = 0) -> dict:
    """The figures of one flight (SI units, angles in degrees), JSON-ready.

    x is forward and z up, both relative to the start; pitch is nose up.
    """
    last = record.last(flight)
    com = record.com_m[flight, : last + 1]
    sim_time = float(record.sim_time_s[flight])
    final = record.final_com_m[flight]
    tracking = record.flap_rad[flight, : last + 1, 0] - record.flap_target_rad[: last + 1]
    return {
        "sim_time_s": sim_time,
        "steps": int(record.steps[flight]),
        "terminated": record.terminated[flight],
        "failure": record.failure[flight],
        "final_x_m": float(final[0]),
        "final_y_m": float(final[1]),
        "final_z_m": float(final[2]),
        "min_z_m": float(min(com[:, 2].min(), final[2])),
        "max_z_m": float(max(com[:, 2].max(), final[2])),
        "initial_pitch_deg": math.degrees(float(record.pitch_rad[flight, 0])),
        "final_pitch_deg": math.degrees(float(record.final_pitch_rad[flight])),
        "mean_forward_speed_mps": float(final[0]) / sim_time if sim_time > 0 else 0.0,
        "max_flap_tracking_error_deg": math.degrees(float(np.abs(tracking).max())),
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
