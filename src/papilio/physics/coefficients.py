"""The quasisteady model's translational coefficients: its named sets and their glide polars.

Every set has the plugin's two forms, a and the phases in degrees:

    C_L(a) = l0 + l1 sin(l2 a - l3),   C_D(a) = d0 - d1 cos(d2 a - d3)

``aero.coefficients`` names one (papilio.physics.aero.AeroParams); 'custom' flies
``aero.lift_coefficients`` and ``aero.drag_coefficients`` instead.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

DICKINSON_1999_LIFT = (0.225, 1.58, 2.13, 7.20)
"""C_L of Dickinson, Lehmann & Sane 1999, Science 284:1954 (a robotic Drosophila
wing, Re about 100-200), as later quasi-steady models quote it: the paper's own
equations were not read, the constants agree across the public code that cites it."""
DICKINSON_1999_DRAG = (1.92, 1.55, 2.04, 9.82)
"""C_D of Dickinson, Lehmann & Sane 1999: read as the lift."""
BUTTERFLY_REYNOLDS = 3500.0
"""A swallowtail wing's Reynolds number U c / nu in cruise: 1.6 m/s, the 3.31 cm mean
chord, nu = 1.5e-5 m^2/s give 3,530. Assumption: that figure, not a measured one."""
LAMINAR_FRICTION = 2.66
"""A flat plate's laminar friction drag on both faces, C_f = LAMINAR_FRICTION / sqrt(Re)
(Blasius' 1.328 per face; the afpt package's calcCDf.lam, Klein Heerenbrink et al.
2015, computes the same)."""


ZERO_LIFT_BLEND_DEG = math.degrees(2 * math.atan(9 / 1024))  # 1.007
"""Below this angle of attack, deg, the lift of a set whose formula gives C_L(0) != 0
(Dickinson et al. 1999's gives 0.027: its fit crosses zero at -0.46 deg) is blended
linearly to zero at 0 deg, as the plugin flies it. A two-sided sheet's lift changes
side with the sign of v . n, so without the blend it would jump by 2 C_L(0) q dA
there, and a panel lying edge-on would turn the rounding of v . n (1e-17 m/s) into a
force. Assumption: the width, about 1 deg, put on a knot of the plugin's C_L table
(t = tan(a/2) = 9/1024) so that none of its cubic pieces spans the blend's corner."""


def dickinson_lift(angle_deg, coefficients=DICKINSON_1999_LIFT):
    """C_L = l0 + l1 sin(l2 a - l3) at angles of attack angle_deg (degrees): the
    formula alone (flown_lift gives what the plugin flies)."""
    l0, l1, l2, l3 = coefficients
    return l0 + l1 * np.sin(np.radians(l2 * np.asarray(angle_deg, dtype=float) - l3))


def flown_lift(angle_deg, coefficients=DICKINSON_1999_LIFT):
    """C_L as the plugin flies it at angles of attack angle_deg in [0, 90] (degrees):
    the formula, less C_L(0) (1 - a / ZERO_LIFT_BLEND_DEG) below the blend, so that
    it is 0 at 0 deg."""
    angle = np.asarray(angle_deg, dtype=float)
    lift0 = float(dickinson_lift(0.0, coefficients))
    blend = lift0 * np.clip(1.0 - angle / ZERO_LIFT_BLEND_DEG, 0.0, 1.0)
    return dickinson_lift(angle, coefficients) - blend


def dickinson_drag(angle_deg, coefficients=DICKINSON_1999_DRAG):
    """C_D = d0 - d1 cos(d2 a - d3) at angles of attack angle_deg (degrees)."""
    d0, d1, d2, d3 = coefficients
    return d0 - d1 * np.cos(np.radians(d2 * np.asarray(angle_deg, dtype=float) - d3))


@dataclasses.dataclass(frozen=True)
class GlidePolar:
    """What a set's C_L against C_D says of a wing gliding at a fixed angle."""

    drag_at_zero: float
    """C_D(0): the zero-incidence drag."""
    best_lift_to_drag: float
    """The largest C_L / C_D over 0-90 deg."""
    best_angle_deg: float
    """Where it is, deg."""
    max_lift: float
    """The largest C_L over 0-90 deg."""
    max_lift_angle_deg: float
    """Where it is, deg."""


@dataclasses.dataclass(frozen=True)
class CoefficientSet:
    """A named pair of coefficient forms, with where each number comes from."""

    name: str
    lift: tuple[float, float, float, float]
    drag: tuple[float, float, float, float]
    source: str

    def lift_coefficient(self, angle_deg):
        """C_L at angle_deg in [0, 90] deg, as the plugin flies it (flown_lift)."""
        return flown_lift(angle_deg, self.lift)

    def drag_coefficient(self, angle_deg):
        return dickinson_drag(angle_deg, self.drag)

    def polar(self, step_deg: float = 1e-3) -> GlidePolar:
        """The glide polar on a grid of step_deg over [0, 90] deg."""
        angle = np.arange(0.0, 90.0 + step_deg / 2, step_deg)
        lift, drag = self.lift_coefficient(angle), self.drag_coefficient(angle)
        ratio = np.divide(lift, drag, out=np.full_like(lift, -np.inf), where=drag > 0)
        best, top = int(np.argmax(ratio)), int(np.argmax(lift))
        return GlidePolar(float(drag[0]), float(ratio[best]), float(angle[best]),
                          float(lift[top]), float(angle[top]))


def _normal_force() -> CoefficientSet:
    """A thin flat plate's force normal to it, C_N(a) = C_N90 sin a, and its laminar
    friction C_f along the flow: C_L = C_N90 sin a cos a, C_D = C_f + C_N90 sin^2 a."""
    normal = float(dickinson_drag(90.0))  # 3.461
    friction = LAMINAR_FRICTION / math.sqrt(BUTTERFLY_REYNOLDS)  # 0.0450
    half = 0.5 * normal
    return CoefficientSet(
        "normal_force", (0.0, half, 2.0, 0.0), (friction + half, half, 2.0, 0.0),
        "The direction: Usherwood & Ellington 2002 (J. Exp. Biol. 205:1547, revolving model"
        " hawkmoth wings): the pressure difference across a thin flat wing dominates both"
        " force components and separation at the leading edge prevents leading-edge suction,"
        " so the force is normal to the wing (horizontal / vertical = tan a); their paper II"
        " (205:1565) finds high coefficients from Re 1,100 to 26,000 and its bumblebee and"
        " hawkmoth wings agreeing with Drosophila's (Re about 200). Assumption: the size,"
        " C_N90 = Dickinson et al. 1999's C_D(90 deg) = 3.461, and C_N = C_N90 sin a (their"
        " figures were not read). Assumption: C_f = 2.66 / sqrt(Re) = 0.045 at Re = 3,500,"
        " a laminar flat plate's friction on both faces.")


SETS: dict[str, CoefficientSet] = {
    "dickinson1999": CoefficientSet(
        "dickinson1999", DICKINSON_1999_LIFT, DICKINSON_1999_DRAG,
        "Dickinson, Lehmann & Sane 1999 (Science 284:1954): a revolving robotic Drosophila"
        " wing at Re about 100-200; the constants as the quasi-steady models that cite it"
        " quote them (the paper's equations were not read)"),
    "normal_force": _normal_force(),
}
"""The named sets (aero.coefficients)."""
CUSTOM = "custom"
"""aero.coefficients' value for aero.lift_coefficients and aero.drag_coefficients."""
