"""papilio.drive's plugin_state as Python reads it: the named slots' offsets, the
statuses and the end reasons, as the compiled plugin lays them out (read from the
library, csrc/drive/plugin.c's kStateSlots), and a flight's end and sums read from it
(read_state). papilio.compiled.drive gives every name here too.
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

from papilio import _native
from papilio.flight.params import ALTITUDE, COMPLETE, NUMERICAL, TIME

STATE_SLOTS = _native.drive_state_slots()
"""The named slots of the instance's plugin_state, name -> (offset, size), as the
compiled plugin lays them out (csrc/drive/plugin.c, kStateSlots)."""


def _slot(name: str) -> int | slice:
    offset, size = STATE_SLOTS[name]
    return offset if size == 1 else slice(offset, offset + size)


# plugin_state offsets (an index, or a slice for a slot of several numbers)
STATUS, STEPS, SCORE, POSITIVE_WORK, NET_WORK = (
        _slot(name) for name in ("status", "steps", "score", "positive_work", "net_work"))
COM0, FINAL_COM, FINAL_PITCH = _slot("com0"), _slot("final_com"), _slot("final_pitch")
FEATHER = _slot("feather")
"""Feathering commands, left and right."""
AMPLITUDE, OFFSET = _slot("amplitude"), _slot("offset")
"""Amplitude factors and offsets: left from, to; right from, to."""
LAST_CONTROL, LAST_STEP, STARTED = _slot("last_control"), _slot("last_step"), _slot("started")
NEXT_TARGET, CLOSEST = _slot("next_target"), _slot("closest")
"""A course's next point, and the closest approach to it, m."""
FEATHER_FROM = _slot("feather_from")
"""The feathering commands before the latest, left and right: where command_shape
linear ramps from."""
ABDOMEN = _slot("abdomen")
"""The abdomen's target, rad (0 for a butterfly without one)."""
OBSERVED, COM = _slot("observed"), _slot("com")
"""Every input (INPUT_NAMES' order, each in its field's unit, unscaled) and the body's
centre of mass relative to the start (world, m) on the state that the latest control
period starts from, written for every network, external too (what papilio.env
observes)."""
LAST_OBSERVED = _slot("last_observed")
"""The step of OBSERVED and COM."""
PROGRESS, REWARD = _slot("progress"), _slot("reward")
"""The reward's progress at the latest control period's start, and the reward of the
period that ended there, then its terms (csrc/drive/reward.c: papilio.tasks.task's
rewards, each task's reward_terms in order, 0 past the last)."""
INPUT_NAMES = _native.drive_input_names()
"""The inputs of OBSERVED, in order (papilio.control.signals.INPUTS' names)."""
WEIGHTS = _native.library().papilio_drive_weights_offset()
"""Where the network's weights start in the instance's plugin_state (a course's
pass times, then its points, follow them)."""
Status = enum.IntEnum("Status", [(name.upper(), code) for code, name in
                                 enumerate(_native.drive_status_names())])
"""The values of plugin_state's STATUS: FLYING, LEFT_BAND, NON_FINITE, TOO_FAST,
COMPLETE (the compiled plugin's names)."""
STATUS_REASONS = {Status.FLYING: (TIME, ""),
                  Status.LEFT_BAND: (ALTITUDE, ""),
                  Status.NON_FINITE: (NUMERICAL, "non-finite state"),
                  Status.TOO_FAST: (NUMERICAL, "body speed above {speed} m/s"),
                  Status.COMPLETE: (COMPLETE, "")}
"""Termination reason and failure text of each status value (the Python path's)."""


@dataclasses.dataclass(frozen=True)
class DriveState:
    """A flight's end and sums as the plugin kept them, (n,) arrays."""

    status: np.ndarray
    steps: np.ndarray
    score: np.ndarray
    positive_work_j: np.ndarray
    net_work_j: np.ndarray
    final_com_m: np.ndarray
    """(n, 3) centre of mass at the last counted step, relative to the start, m."""
    final_pitch_rad: np.ndarray
    course_reached_s: np.ndarray | None = None
    """(n, K) when each point of the course was passed, s (NaN: not); None without one."""
    course_closest_m: np.ndarray | None = None
    """(n,) the closest approach to the next point, m; None without a course."""


def read_state(state: np.ndarray, nweight: int = 0, ntarget: int = 0) -> DriveState:
    """The DriveState of (n, nstate) rows of the drive's plugin_state, whose
    network has nweight weights and whose course ntarget points."""
    state = np.atleast_2d(state)
    course_state = {}
    if ntarget:
        start = WEIGHTS + nweight
        course_state = {"course_reached_s": state[:, start:start + ntarget].copy(),
                        "course_closest_m": state[:, CLOSEST].copy()}
    return DriveState(status=state[:, STATUS].astype(int), steps=state[:, STEPS].astype(np.int64),
                      score=state[:, SCORE].copy(),
                      positive_work_j=state[:, POSITIVE_WORK].copy(),
                      net_work_j=state[:, NET_WORK].copy(),
                      final_com_m=state[:, FINAL_COM].copy(),
                      final_pitch_rad=state[:, FINAL_PITCH].copy(), **course_state)


def reason(status: int, divergence_speed_m_s: float) -> tuple[str, str]:
    """(terminated, failure) of a status value, as the Python path words them."""
    terminated, failure = STATUS_REASONS[int(status)]
    return terminated, failure.format(speed=divergence_speed_m_s)
