"""The flapping drive: a periodic flapping-angle curve from a keyframe table.

A keyframe table lists the flapping angle at phases of one wingbeat; the curve
through them is a periodic, shape-preserving cubic (PCHIP on the table wrapped
around one period), so it never leaves the range of its keyframes and has a
continuous first derivative. Angles in rad inside; the CSV holds degrees.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np
from scipy.interpolate import PchipInterpolator

from papilio import parameters
from papilio.parameters import param
from papilio.physics import morphology


MIN_PHASE_STEP = 1e-6
"""Least phase between neighbouring keyframes, of a wingbeat (closer ones give the curve
slopes without bound)."""


class FlappingError(ValueError):
    """A flapping parameter or keyframe table is invalid; the message names it."""


@dataclasses.dataclass(frozen=True)
class FlappingParams:
    """What drives the flapping joints."""

    SECTION: ClassVar[str] = "flapping"
    """Its config section."""

    frequency_hz: float = param(10.0, unit="Hz", bounds="[0.1, 1000]", plugin="frequency",
                                source="Assumption: the swallowtail scale (PAPER.md)",
                                doc="Wingbeat frequency.")
    keyframes: str = param("flapping_ooe2009.csv", unit="", source="see the file",
                           doc="Keyframe CSV (phase, angle_deg): a file in papilio/data or a"
                               " path.")

    def validate(self) -> None:
        parameters.check(self, self.SECTION, FlappingError)

def stroke_keyframes(downstroke_fraction: float, low_rad: float, high_rad: float,
                     per_stroke: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Keyframes of a smooth asymmetric wingbeat: half-cosine strokes.

    Phase 0 is the top of the stroke (high_rad); the downstroke to low_rad
    takes downstroke_fraction of the period, the upstroke the rest. Each
    stroke gets per_stroke keyframes, so the turning points are keyframes.

    Returns:
      phase (2 per_stroke,) in [0, 1) and angle (2 per_stroke,) in rad.
    """
    if not 0 < downstroke_fraction < 1:
        raise FlappingError(f"downstroke_fraction must be in (0, 1), got {downstroke_fraction}")
    mid, amplitude = (low_rad + high_rad) / 2, (high_rad - low_rad) / 2
    a = np.arange(per_stroke) / per_stroke
    phase = np.concatenate([a * downstroke_fraction,
                            downstroke_fraction + a * (1 - downstroke_fraction)])
    angle = np.concatenate([mid + amplitude * np.cos(np.pi * a),
                            mid - amplitude * np.cos(np.pi * a)])
    return phase, angle


class FlappingCurve:
    """Flapping angle q(t), rate and acceleration; positive raises the wing.

    Args:
      phase: (n,) keyframe phases in [0, 1), strictly increasing.
      angle_rad: (n,) flapping angles at those phases, rad.
      frequency_hz: wingbeats per second.
    """

    def __init__(self, phase: np.ndarray, angle_rad: np.ndarray, frequency_hz: float):
        phase = np.asarray(phase, dtype=float)
        angle_rad = np.asarray(angle_rad, dtype=float)
        if phase.ndim != 1 or phase.shape != angle_rad.shape or len(phase) < 3:
            raise FlappingError("a flapping curve needs at least 3 keyframes (phase, angle)")
        if phase[0] < 0 or phase[-1] >= 1 or np.any(np.diff(phase) <= 0):
            raise FlappingError("keyframe phases must increase strictly within [0, 1)")
        if min(np.diff(phase).min(), phase[0] + 1 - phase[-1]) < MIN_PHASE_STEP:
            raise FlappingError(f"keyframe phases must lie at least {MIN_PHASE_STEP:g} of a"
                                " wingbeat apart, the last from the first one's next too")
        self.phase = phase
        self.angle_rad = angle_rad
        self.frequency_hz = float(frequency_hz)
        # wrap the table so that the interpolant's slopes at the ends of one
        # period see the neighbours of the next and previous periods
        wrap = min(3, len(phase) - 1)
        knots = np.concatenate([phase[-wrap:] - 1, phase, phase[:wrap] + 1])
        values = np.concatenate([angle_rad[-wrap:], angle_rad, angle_rad[:wrap]])
        self._spline = PchipInterpolator(knots, values)
        self._rate = self._spline.derivative(1)
        self._acceleration = self._spline.derivative(2)

    @classmethod
    def from_csv(cls, name: str, frequency_hz: float) -> "FlappingCurve":
        """Load a keyframe table (columns phase, angle_deg; '#' comments)."""
        try:
            table = morphology.read_table(name, ("phase", "angle_deg"))
        except morphology.MorphologyError as error:
            raise FlappingError(f"flapping.keyframes: {error}") from None
        try:
            return cls(table[:, 0], np.radians(table[:, 1]), frequency_hz)
        except FlappingError as error:
            raise FlappingError(f"flapping.keyframes ({name}): {error}") from None

    @classmethod
    def from_params(cls, params: FlappingParams) -> "FlappingCurve":
        params.validate()
        return cls.from_csv(params.keyframes, params.frequency_hz)

    @property
    def period_s(self) -> float:
        return 1.0 / self.frequency_hz

    @property
    def range_rad(self) -> tuple[float, float]:
        """Smallest and largest angle of the curve (those of its keyframes)."""
        return float(self.angle_rad.min()), float(self.angle_rad.max())

    def _phase(self, time_s: np.ndarray) -> np.ndarray:
        return np.mod(np.asarray(time_s, dtype=float) * self.frequency_hz, 1.0)

    def angle(self, time_s) -> np.ndarray:
        """Flapping angle at time_s, rad (same shape as time_s)."""
        return self._spline(self._phase(time_s))

    def rate(self, time_s) -> np.ndarray:
        """Flapping angular velocity, rad/s."""
        return self._rate(self._phase(time_s)) * self.frequency_hz

    def acceleration(self, time_s) -> np.ndarray:
        """Flapping angular acceleration, rad/s^2 (piecewise linear in time)."""
        return self._acceleration(self._phase(time_s)) * self.frequency_hz**2

    def check_within(self, joint_range_rad: tuple[float, float]) -> None:
        """Raise FlappingError if the curve leaves the flapping joint's range."""
        lo, hi = self.range_rad
        jlo, jhi = joint_range_rad
        if lo < jlo - 1e-9 or hi > jhi + 1e-9:
            raise FlappingError(
                f"flapping.keyframes: the curve spans [{math.degrees(lo):.2f},"
                f" {math.degrees(hi):.2f}] deg, outside butterfly.flap_range_deg"
                f" [{math.degrees(jlo):.2f}, {math.degrees(jhi):.2f}]")

    def state(self, time_s) -> np.ndarray:
        """+1 while the wings go up, -1 while they go down (Ooe et al.'s input)."""
        return np.where(self.rate(time_s) > 0, 1.0, -1.0)
