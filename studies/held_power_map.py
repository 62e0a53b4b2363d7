"""What the swallowtail's wings can give, and at what power, with the body held.

The shipped cruise's model (the swallowtail with its wings' air as armature, force normal
to the wings) with its body welded to the world at a pitch in a wind of SPEED_M_S from
ahead (the body's free joint removed, so the welded body takes the wings' reaction and
does no work), flaps the
swallowtail curve scaled by an amplitude factor about its centre, and feathers to one
angle in the downstroke and another in the upstroke (a smooth switch, tanh of the
flapping rate, so that no servo gets a step). Over wingbeats 2 and 3 it measures:

  support    the mean vertical aerodynamic force / weight;
  thrust     the mean forward aerodynamic force / weight (the body's own drag included);
  down, up   the vertical impulse of the downstroke and of the upstroke, weight x period;
  power      the servos' positive power (actuator and joint damping), W per kg of
             butterfly (the four joints).

and prints, for each body pitch, the least power among the kinematics that support the
weight (support >= 1) with thrust >= 0, with their impulses. --wide flies a feathering
joint of -30 ... +40 deg (and feathering angles over it) instead of -5 ... +20.

    .venv/bin/python studies/held_power_map.py [--wide] [--json F]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import pathlib

import mujoco
import numpy as np

from papilio.config import factory
from papilio.config import schema as config
from papilio.control import networks
from papilio.physics import aero
from papilio.runs import folders as runs

SPEED_M_S = 2.0
"""The body's forward speed, m/s: the cruise fitness's target."""
AMPLITUDES = (0.85, 1.0, 1.2)
"""Amplitude factors of the curve (the shipped cruise's range)."""
PITCHES_DEG = (0.0, 10.0, 20.0, 30.0)
"""Body pitch, deg: butterflies' mean body angle, 0-30 deg."""
FEATHER_DEG = (-5.0, 0.0, 5.0, 10.0, 15.0, 20.0)
WIDE_FEATHER_DEG = (-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0, 40.0)
WIDE_RANGE_DEG = (-30.0, 40.0)
SWITCH = 0.3
"""The feathering switch's width: tanh(rate / (SWITCH x the curve's top rate))."""


def _held(butterfly, pitch_rad: float) -> mujoco.MjModel:
    """The butterfly's model with its body welded to the world at pitch_rad, its centre
    of mass where it starts (its free joint removed)."""
    spec = butterfly.spec.copy()
    body = spec.body("body")
    spec.delete(body.first_joint())
    body.quat = [math.cos(pitch_rad / 2), 0.0, -math.sin(pitch_rad / 2), 0.0]  # nose up
    return spec.compile()


def held_wingbeats(run_config: config.RunConfig, amplitude: float, pitch_deg: float,
                   down_deg: float, up_deg: float) -> dict:
    """The figures of one held flight (the module's docstring) over wingbeats 2 and 3."""
    rc = dataclasses.replace(run_config, aero=dataclasses.replace(
        run_config.aero, wind_m_s=(-SPEED_M_S, 0.0, 0.0)))
    butterfly, curve = factory.build(rc)
    m, b = _held(butterfly, math.radians(pitch_deg)), butterfly
    data = mujoco.MjData(m)
    dt, period = rc.flight.dt_s, 1 / rc.flapping.frequency_hz
    nstep, first = round(3 * period / dt), round(period / dt)
    time = np.arange(nstep) * dt
    angle, rate = curve.angle(time), curve.rate(time)
    beat = curve.angle(np.linspace(0, period, 2001))
    centre = (beat.max() + beat.min()) / 2
    flap = centre + amplitude * (angle - centre)
    flap_rate, flap_acc = amplitude * rate, amplitude * curve.acceleration(time)
    mid, half = math.radians(down_deg + up_deg) / 2, math.radians(up_deg - down_deg) / 2
    feather = mid + half * np.tanh(rate / (SWITCH * np.abs(rate).max()))
    feather_rate = np.gradient(feather, dt)
    feather_acc = np.gradient(feather_rate, dt)
    flap_command = b.servo.feedforward(flap, flap_rate, flap_acc)
    feather_command = b.servo.feedforward(feather, feather_rate, feather_acc)
    dofs = m.jnt_dofadr[m.actuator_trnid[:, 0]]
    qpos = m.jnt_qposadr[m.actuator_trnid[:, 0]]
    data.qpos[qpos[b.flap_ctrl]], data.qpos[qpos[b.feather_ctrl]] = flap[0], feather[0]
    data.qvel[dofs[b.flap_ctrl]], data.qvel[dofs[b.feather_ctrl]] = flap_rate[0], feather_rate[0]
    force, power = np.zeros((nstep, 3)), np.zeros(nstep)
    for step in range(nstep):
        data.ctrl[b.flap_ctrl] = flap_command[step]
        data.ctrl[b.feather_ctrl] = feather_command[step]
        mujoco.mj_step(m, data)
        # a servo is its actuator and its joint's damping (papilio.physics.model.ServoParams),
        # whose work the step counts on the new velocity as papilio.flight.budget does
        velocity = data.qvel[dofs]
        servo = m.actuator_gear[:, 0] * data.actuator_force - m.dof_damping[dofs] * velocity
        power[step] = np.maximum(servo * velocity, 0.0).sum()
        if step >= first:
            # the air's force on every body: the welded body's share goes into the weld,
            # so sum the panels' forces (papilio.physics.aero; this runs mj_forward)
            force[step] = aero.panel_forces(m, data).force.sum(axis=0)
        if not np.isfinite(data.qpos).all():
            return {"support": math.nan}
    weight = rc.butterfly.total_mass_kg * 9.81
    kept = slice(first, nstep)
    down = rate[kept] < 0
    beats = (nstep - first) * dt / period
    return {"amplitude": amplitude, "pitch_deg": pitch_deg, "down_deg": down_deg,
            "up_deg": up_deg, "support": float(force[kept, 2].mean() / weight),
            "thrust": float(force[kept, 0].mean() / weight),
            "down": float(force[kept][down, 2].sum() * dt / (weight * period) / beats),
            "up": float(force[kept][~down, 2].sum() * dt / (weight * period) / beats),
            "power_w_kg": float(power[kept].mean() / rc.butterfly.total_mass_kg)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wide", action="store_true")
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args()
    run_config = config.load(networks.resolve("cruise") / runs.CONFIG)
    angles = FEATHER_DEG
    if args.wide:
        angles = WIDE_FEATHER_DEG
        run_config = dataclasses.replace(run_config, butterfly=dataclasses.replace(
            run_config.butterfly, feather_range_rad=tuple(map(math.radians, WIDE_RANGE_DEG))))
    rows = [held_wingbeats(run_config, *point)
            for point in itertools.product(AMPLITUDES, PITCHES_DEG, angles, angles)]
    rows = [row for row in rows if math.isfinite(row["support"])]
    for pitch in PITCHES_DEG:
        flying = [row for row in rows if row["pitch_deg"] == pitch and row["support"] >= 1
                  and row["thrust"] >= 0]
        if not flying:
            top = max((row for row in rows if row["pitch_deg"] == pitch),
                      key=lambda row: row["support"])
            print(f"pitch {pitch:4.0f} deg: none supports the weight with thrust; the most"
                  f" support {top['support']:.2f} (thrust {top['thrust']:+.2f})")
            continue
        best = min(flying, key=lambda row: row["power_w_kg"])
        print(f"pitch {pitch:4.0f} deg: {len(flying)} of {len(rows) // len(PITCHES_DEG)}"
              f" fly; least power {best['power_w_kg']:.1f} W/kg at amplitude"
              f" {best['amplitude']}, feathering {best['down_deg']:+.0f} / {best['up_deg']:+.0f}"
              f" deg: support {best['support']:.2f}, thrust {best['thrust']:+.2f}, impulse"
              f" down {best['down']:.2f}, up {best['up']:+.2f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
