"""Feathering controllers: observations in, one feathering angle per flight out.

A controller sees a batch of flights at once and returns the feathering angle
(rad, positive lifts the leading edge) for both wings of each. It is called
once per control step with the observations of Ooe et al.'s network.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Mapping, Protocol

import numpy as np


@dataclasses.dataclass(frozen=True)
class Observation:
    """What a controller sees of n flights at one control step."""

    time_s: float
    """Simulation time, s."""
    pitch_rad: np.ndarray
    """(n,) body pitch, nose up positive, rad."""
    altitude_m: np.ndarray
    """(n,) body centre-of-mass height relative to the start, m."""
    flap_rad: np.ndarray
    """(n,) flapping angle of the left wing, rad (the right one mirrors it)."""
    flap_state: np.ndarray
    """(n,) +1 while the wings go up, -1 while they go down."""


class Controller(Protocol):
    """Sets the feathering of n flights from their observations."""

    closed_loop: bool
    """False if the output never depends on the observations, so the
    simulation may call it once and hold its output."""

    def __call__(self, observation: Observation) -> np.ndarray:
        """(n,) feathering angle, rad; clipped to the joint's range by the caller."""
        ...


class ZeroFeathering:
    """Feathering held at 0: Ooe et al.'s flapping-only experiment."""

    closed_loop = False

    def __call__(self, observation: Observation) -> np.ndarray:
        return np.zeros_like(observation.pitch_rad)


CONTROLLERS: Mapping[str, Callable[[], Controller]] = {
    "zero": ZeroFeathering,
}
