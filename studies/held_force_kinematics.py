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
angle and rate errors against the curve (docs/guides/fast-mode.md):

    .venv/bin/python studies/held_force_kinematics.py
"""

from __future__ import annotations

import convergence

from papilio.config import schema as config
from papilio.physics import model

PAPER_DT_S = convergence.PAPER_DT_S
SERVO_RAD_S = 3000.0


def held(multiple: float, mode: str = "servo", shift: float = 0.0
         ) -> tuple[float, float, float]:
    """(mean vertical force over wingbeats 2 and 3 / weight, the servo's largest
    angle error, rad, and rate error, rad/s) with the body held
    (convergence.held_force), the wings set as mode says before every step;
    shift: the servo command's lead, in steps."""
    setting = convergence.Setting(dt_s=PAPER_DT_S * multiple, servo_rad_s=SERVO_RAD_S)
    dt, errors, dofs = setting.dt_s, [0.0, 0.0], []

    def set_wings(flights, data, step, t):
        m, b, curve = flights.butterfly.model, flights.butterfly, flights.curve
        if not dofs:
            dofs.extend(m.joint(name).dofadr[0] for name in ("flap_left", "flap_right"))
        now, before = curve.angle(t), curve.angle(t - dt)
        if mode == "prescribed":
            data.qpos[b.flap_qpos], data.qvel[dofs] = now, curve.rate(t)
        elif mode in ("secant", "midpoint"):
            data.qpos[b.flap_qpos] = now if mode == "secant" else (now + before) / 2
            data.qvel[dofs] = (now - before) / dt
        if t >= 1 / curve.frequency_hz - 1e-12:  # wingbeats 2 and 3
            errors[0] = max(errors[0], abs(data.qpos[b.flap_qpos[0]] - now))
            errors[1] = max(errors[1], abs(data.qvel[dofs[0]] - curve.rate(t)))

    force = convergence.held_force("ooe2009", setting, set_wings, shift)[2]
    weight = (config.from_dict({"preset": "ooe2009"}).butterfly.total_mass_kg
              * model.GRAVITY_M_S2)
    return force / weight, errors[0], errors[1]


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
