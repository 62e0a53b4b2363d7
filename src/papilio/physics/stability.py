"""Time-step stability of explicit drag (eqs. 2-4 of Ooe et al.).

A plate of areal density sigma (= mass / area = D rho_p) moving along its
normal at speed v under F = -1/2 A rho cd v^2 and explicit Euler keeps its
direction (v' > -v) only if

    dt < 4 sigma / (rho cd v).                                  (eq. 4)

For a rotating plate (a wing about its hinge at angular speed w) the same
argument on I w' = -1/2 rho cd w^2 sum(A r^3) gives

    dt < 4 sum(sigma A r^2) / (rho cd w sum(A r^3)).

The servos add their own explicit bound, dt < 2 / wn (their stiffness is
integrated explicitly; their damping implicitly).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from papilio.physics import aero, flapping, model, morphology


@dataclasses.dataclass(frozen=True)
class Bound:
    """One stability bound."""

    what: str
    speed: str
    dt_max_s: float


def bounds(butterfly: morphology.ButterflyParams, aero_params: aero.AeroParams,
           servo: model.ServoParams, curve: flapping.FlappingCurve,
           body_speed_m_s: float = 1.0) -> list[Bound]:
    """Eq. 4 for the wings and the body, and the servo bound.

    Args:
      body_speed_m_s: the body's expected flight speed, m/s (assumption).
    """
    rho, cd = aero_params.rho_kg_m3, aero_params.cd
    time = np.linspace(0.0, curve.period_s, 2001)
    flap_rate = float(np.abs(curve.rate(time)).max())
    result = []

    vertices, faces = morphology.wing_mesh(butterfly)
    area = morphology.triangle_areas(vertices, faces)
    radius = np.abs(vertices[faces].mean(axis=1)[:, 1])  # from the flapping axis (x)
    sigma = butterfly.wing_mass_kg / area.sum()
    result.append(Bound("wing, rotation about the flapping hinge",
                        f"{math.degrees(flap_rate):.0f} deg/s (curve's peak)",
                        4 * sigma * np.sum(area * radius**2)
                        / (rho * cd * flap_rate * np.sum(area * radius**3))))
    tip_speed = flap_rate * np.abs(vertices[:, 1]).max()
    result.append(Bound("wing, translation along its normal", f"{tip_speed:.2f} m/s (tip)",
                        4 * sigma / (rho * cd * tip_speed)))

    vertices, faces = morphology.body_mesh(butterfly)
    normal = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                      vertices[faces[:, 2]] - vertices[faces[:, 0]]) / 2
    for axis, name in ((0, "forward (x)"), (2, "vertical (z)")):
        windward = np.clip(normal[:, axis], 0, None).sum()  # projected area facing it
        # the whole butterfly's mass moves with the body
        sigma_body = butterfly.total_mass_kg / windward
        result.append(Bound(f"body, translation {name}", f"{body_speed_m_s:.2f} m/s (assumed)",
                            4 * sigma_body / (rho * cd * body_speed_m_s)))
    result.append(Bound("wing servos (explicit stiffness)",
                        f"wn = {servo.natural_frequency_rad_s:.3g} rad/s",
                        2 / servo.natural_frequency_rad_s))
    return result


def scaled(butterfly: morphology.ButterflyParams, factor: float) -> morphology.ButterflyParams:
    """The same butterfly scaled by factor in size at the same density."""
    return dataclasses.replace(
        butterfly,
        body_mass_kg=butterfly.body_mass_kg * factor**3,
        wing_mass_kg=butterfly.wing_mass_kg * factor**3,
        wing_length_m=butterfly.wing_length_m * factor,
        body_length_m=butterfly.body_length_m * factor,
        hinge_pos_m=tuple(x * factor for x in butterfly.hinge_pos_m))


def binding(result: list[Bound]) -> Bound:
    """The smallest bound: the one that sets the largest stable step."""
    return min(result, key=lambda bound: bound.dt_max_s)
