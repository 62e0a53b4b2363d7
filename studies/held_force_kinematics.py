"""Where the held-body force's error comes from: the wing's kinematics under Euler.

The paper's butterfly with its body held (as studies/convergence.py's force
measure), 3000 rad/s servos, flown at 1, 4, 6 and 12 times the paper's step with
the wing's flapping angle and rate set before every step in one of four ways,
and compared with the servo-driven flight at a quarter of the paper's step:

  servo       the servo follows the curve (as a flight does);
  prescribed  the curve's angle and rate at the step's time, exactly;
  secant      the curve's angle at the step and its mean rate over the last step
              (what Euler's servo-driven wing has: q_n = q_{n-1} + dt v_n);
  midpoint    the same mean rate with the angle half a step earlier;

and the servo with its command shifted by a quarter to a whole step. Prints
each's vertical force error as a share of the weight, and the servo's largest
angle and rate errors against the curve (README "Fast mode"):

    .venv/bin/python studies/held_force_kinematics.py
"""

from __future__ import annotations

import mujoco
import numpy as np

import convergence

PAPER_DT_S = convergence.PAPER_DT_S
SERVO_RAD_S = 3000.0


def held(multiple: float, mode: str = "servo", shift: float = 0.0
         ) -> tuple[float, float, float]:
    """(mean vertical force over wingbeats 2 and 3 / weight, the servo's largest
    angle error, rad, and rate error, rad/s) with the body held, the wings set as
    mode says before every step; shift: the servo command's lead, in steps."""
    setting = convergence.Setting(dt_s=PAPER_DT_S * multiple, servo_rad_s=SERVO_RAD_S)
    run = convergence.run_config("ooe2009", setting, duration_s=0.3, altitude_limit_m=1e9)
    flights = convergence.flights(run, setting)
    m, b, curve = flights.butterfly.model, flights.butterfly, flights.curve
    data = mujoco.MjData(m)
    qpos0, qvel0 = flights.initial_qpos(), flights.initial_qvel()
    data.qpos[:], data.qvel[:] = qpos0, qvel0
    dt, period = setting.dt_s, 1 / run.flapping.frequency_hz
    nstep, first = round(3 * period / dt), round(period / dt)
    time = np.arange(nstep) * dt
    lead = time + shift * dt
    command = b.servo.feedforward(curve.angle(lead), curve.rate(lead), curve.acceleration(lead))
    dofs = [m.joint(name).dofadr[0] for name in ("flap_left", "flap_right")]
    force, angle_error, rate_error = 0.0, 0.0, 0.0
    for step in range(nstep):
        data.qpos[:7], data.qvel[:6] = qpos0[:7], qvel0[:6]
        t = time[step]
        now, before = curve.angle(t), curve.angle(t - dt)
        if mode == "prescribed":
            data.qpos[b.flap_qpos], data.qvel[dofs] = now, curve.rate(t)
        elif mode in ("secant", "midpoint"):
            data.qpos[b.flap_qpos] = now if mode == "secant" else (now + before) / 2
            data.qvel[dofs] = (now - before) / dt
        if step >= first:
            angle_error = max(angle_error, abs(data.qpos[b.flap_qpos[0]] - now))
            rate_error = max(rate_error, abs(data.qvel[dofs[0]] - curve.rate(t)))
        data.ctrl[b.flap_ctrl], data.ctrl[b.feather_ctrl] = command[step], 0.0
        mujoco.mj_step(m, data)
        if step >= first:
            force += data.qfrc_passive[2]
    weight = run.butterfly.total_mass_kg * convergence.model.GRAVITY_M_S2
    return force / (nstep - first) / weight, angle_error, rate_error


def main() -> None:
    reference, _, _ = held(0.25)
    for multiple in (1, 4, 6, 12):
        for mode in ("servo", "prescribed", "secant", "midpoint"):
            if mode == "servo" and multiple * PAPER_DT_S * SERVO_RAD_S >= 2:
                continue  # the servo is unstable there
            force, angle, rate = held(multiple, mode)
            servo = (f", angle off {angle:.2e} rad, rate off {rate:.2f} rad/s"
                     if mode == "servo" else "")
            print(f"{multiple:2d} paper steps, {mode:10s}: force"
                  f" {(force - reference) * 100:+.3f} % of the weight{servo}", flush=True)
    for multiple in (4, 6):
        for shift in (0.25, 0.5, 1.0):
            force, _, _ = held(multiple, "servo", shift)
            print(f"{multiple:2d} paper steps, servo led by {shift:g} step: force"
                  f" {(force - reference) * 100:+.3f} % of the weight", flush=True)


if __name__ == "__main__":
    main()
