"""Feathering controllers: observations in, one feathering angle per flight out.

A controller sees a batch of flights at once and returns the feathering angle
(rad, positive lifts the leading edge) for both wings of each. It is called
once per control step with the observations of Ooe et al.'s network.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Protocol

import numpy as np


@dataclasses.dataclass(frozen=True)
class Observation:
    """What a controller sees of n flights at one control step."""

    time_s: float
    """Simulation time, s."""
    flight: np.ndarray
    """(n,) which flights of the batch these are (flights that ended are left out)."""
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


class NeuralFeathering:
    """Ooe et al.'s 4-4-1 feed-forward network, one weight vector per flight.

    Inputs, each scaled to about [-1, 1]: body pitch / (pi/2), altitude
    relative to the start / 0.5 m, flapping angle / (pi/2), flapping state
    (+1 up, -1 down). A hidden layer of four tanh units with biases, one output
    unit with a bias, squashed by (1 + tanh) / 2 onto the feathering range.

    Weight vector layout (NWEIGHT = 25 numbers, stable: it is what is saved):
      [0:16]  hidden weights, row-major (hidden unit i, input j) at 4 i + j
      [16:20] hidden biases
      [20:24] output weights
      [24]    output bias
    The activation, input scaling and biases are papilio's choices: the paper
    does not give them.

    Args:
      weights: (n, 25) one row per flight of the batch, or (25,) for all.
      feather_range_rad: (low, high) of the output, rad.
    """

    closed_loop = True
    NINPUT, NHIDDEN = 4, 4
    NWEIGHT = NINPUT * NHIDDEN + NHIDDEN + NHIDDEN + 1
    PITCH_SCALE_RAD = math.pi / 2
    ALTITUDE_SCALE_M = 0.5
    FLAP_SCALE_RAD = math.pi / 2

    def __init__(self, weights: np.ndarray, feather_range_rad: tuple[float, float]):
        weights = np.asarray(weights, dtype=float)
        if weights.ndim == 1:
            weights = weights[None, :]
        if weights.ndim != 2 or weights.shape[1] != self.NWEIGHT:
            raise ValueError(f"a 4-4-1 network needs weight vectors of length {self.NWEIGHT},"
                             f" got shape {weights.shape}")
        if not np.all(np.isfinite(weights)):
            raise ValueError("network weights must be finite")
        self.weights = weights
        self.low, self.high = feather_range_rad
        n = len(weights)
        self._hidden = weights[:, :16].reshape(n, self.NHIDDEN, self.NINPUT)
        self._hidden_bias = weights[:, 16:20]
        self._output = weights[:, 20:24]
        self._output_bias = weights[:, 24]

    def __call__(self, observation: Observation) -> np.ndarray:
        rows = observation.flight if len(self.weights) > 1 else np.zeros(
            len(observation.flight), dtype=int)
        inputs = np.stack([observation.pitch_rad / self.PITCH_SCALE_RAD,
                           observation.altitude_m / self.ALTITUDE_SCALE_M,
                           observation.flap_rad / self.FLAP_SCALE_RAD,
                           observation.flap_state], axis=-1)
        hidden = np.tanh(np.einsum("nij,nj->ni", self._hidden[rows], inputs)
                         + self._hidden_bias[rows])
        out = np.einsum("ni,ni->n", self._output[rows], hidden) + self._output_bias[rows]
        return self.low + (self.high - self.low) * 0.5 * (1.0 + np.tanh(out))
