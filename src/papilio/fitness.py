"""The fitness H of Ooe et al.'s eq. 5, maximised by the optimisers.

    H = sum over steps t of h(t),   h = x             if |y| <= 0.05 m
                                     h = |1 - y| x     if |y| <= 0.5 m

x: forward distance travelled from the start at step t, m; y: altitude
relative to the start, m. A flight ends when |y| > 0.5 m; a numerical failure
scores minus infinity. Read literally, |1 - y| exceeds 1 for y < 0, so sinking
up to 0.5 m scores more than level flight; the ``corrected`` variant uses
(1 - |y|) x, the likely intent. H is kept on the paper's scale, one term per
paper step of 1/1.2e-4 s, whatever dt the run uses: each step's term is
weighted by dt / (1/1.2e-4 s).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from papilio import simulation

PAPER_DT_S = 1e-4 / 1.2
"""The paper's time step, s: the unit of H's sum."""
VARIANTS = ("literal", "corrected")


class FitnessError(ValueError):
    """An unknown fitness variant; the message lists the known ones."""


@dataclasses.dataclass(frozen=True)
class Eq5:
    """Per-step terms of H (a simulation.StepScore)."""

    variant: str = "literal"
    """'literal' (as printed, the default when reproducing) or 'corrected'."""
    dt_s: float = PAPER_DT_S
    """The run's time step, s."""
    level_band_m: float = 0.05
    """|y| up to which h = x, m. Source: Ooe et al."""
    altitude_limit_m: float = 0.5
    """|y| beyond which a flight ends (and scores no more), m. Source: Ooe et al."""

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise FitnessError(f"unknown fitness {self.variant!r}; choose one of:"
                               f" {', '.join(VARIANTS)}")

    @classmethod
    def of_flight(cls, params: simulation.FlightParams, variant: str) -> "Eq5":
        """Eq. 5 for flights run with params (their dt and altitude band)."""
        return cls(variant, params.dt_s, altitude_limit_m=params.altitude_limit_m)

    def __call__(self, forward_m: np.ndarray, altitude_m: np.ndarray) -> np.ndarray:
        x, y = forward_m, altitude_m
        if self.variant == "literal":
            factor = np.abs(1.0 - y)
        else:
            factor = 1.0 - np.abs(y)
        h = np.where(np.abs(y) <= self.level_band_m, x, factor * x)
        h = np.where(np.abs(y) <= self.altitude_limit_m, h, 0.0)
        return h * (self.dt_s / PAPER_DT_S)


def flight_fitness(record: simulation.FlightRecord) -> np.ndarray:
    """(n,) H of each flight of a record run with an Eq5 score; -inf on failure."""
    failed = np.array([t == simulation.NUMERICAL for t in record.terminated])
    return np.where(failed, -np.inf, record.score)
