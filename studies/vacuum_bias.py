"""The spurious net force of flapping in vacuum, by time step and integrator.

With the air switched off (rho = 1e-12 kg/m^3), the butterfly's joints and
servos are its only forces besides gravity, and they are internal: the centre
of mass of the whole butterfly (body and wings) must fall freely, z = z0 + v0 t
- g t^2 / 2. This script flies the paper's flapping-only flight so, fits that
parabola to the whole butterfly's centre of mass over the flight, and prints
its acceleration's departure from -g as a fraction of g (negative: as if
pushed down); then the same for half-cosine strokes of other downstroke
fractions and sizes, which show where the bias comes from: it vanishes for
strokes symmetric in time and changes sign with the faster stroke.

    .venv/bin/python studies/vacuum_bias.py [--duration 0.3]
"""

import argparse
import dataclasses

import mujoco
import numpy as np

from papilio.flight import analysis
from papilio.flight.flights import Flights
from papilio.flight.params import FlightParams
from papilio.physics import aero, flapping, model

VACUUM = aero.AeroParams(rho_kg_m3=1e-12)
"""No air to speak of: the aerodynamic force is 1e-12 of its usual size."""
INTEGRATORS = {"Euler": mujoco.mjtIntegrator.mjINT_EULER,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT}


def stroke_curve(downstroke_fraction: float, stroke_factor: float = 1.0
                 ) -> flapping.FlappingCurve:
    """Half-cosine strokes about the default curve's centre (-75 ... +90 deg),
    the downstroke taking downstroke_fraction of the wingbeat, the stroke
    stroke_factor times the default's 165 deg."""
    default = flapping.FlappingCurve.from_params(flapping.FlappingParams())
    low, high = default.range_rad
    centre, half = (low + high) / 2, (high - low) / 2 * stroke_factor
    phase, angle = flapping.stroke_keyframes(downstroke_fraction, centre - half, centre + half)
    return flapping.FlappingCurve(phase, angle, default.frequency_hz)


def bias(dt_s: float, integrator: str = "Euler", duration_s: float = 0.3,
         curve: flapping.FlappingCurve | None = None) -> float:
    """The whole butterfly's mean vertical acceleration in vacuum, over g, plus 1:
    0 for free fall, negative where the flapping seems to push it down.
    curve: the flapping (default: the ooe2009 preset's)."""
    butterfly = model.build(aero_params=VACUUM, timestep_s=dt_s)
    butterfly.model.opt.integrator = INTEGRATORS[integrator]
    curve = curve or flapping.FlappingCurve.from_params(flapping.FlappingParams())
    record_steps = max(1, round(1e-3 / dt_s))
    params = dataclasses.replace(FlightParams(), duration_s=duration_s, dt_s=dt_s,
                                 record_dt_s=record_steps * dt_s, altitude_limit_m=1e9)
    record = Flights(butterfly, curve, params, nthread=1).run(1)
    value = analysis.free_fall_departure(butterfly.model, record.qpos[0], params.record_dt_s)
    if np.isnan(value):
        raise SystemExit(f"dt {dt_s:g} s, {integrator}: the flight failed numerically")
    return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=0.3, help="flight time, s")
    args = parser.parse_args()
    for dt in (1e-4 / 1.2, 2e-4 / 1.2):
        for name in INTEGRATORS:
            print(f"dt {dt:.3e} s, {name:12s}: {bias(dt, name, args.duration):+.3%} of g")
    # where it comes from: the stroke's shape, at the paper's dt under Euler
    for fraction in (0.375, 0.5, 0.625):
        for factor in (1.0, 0.5):
            value = bias(1e-4 / 1.2, "Euler", args.duration, stroke_curve(fraction, factor))
            print(f"downstroke {fraction:.3f} of the wingbeat, stroke {165 * factor:5.1f} deg:"
                  f" {value:+.4%} of g")


if __name__ == "__main__":
    main()
