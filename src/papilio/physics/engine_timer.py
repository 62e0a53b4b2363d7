"""MuJoCo's wall-clock timer, left out of papilio's own flights.

MuJoCo calls ``mjcb_time`` twice for each stage of every step (position,
velocity, actuation, acceleration, integration, ...) to fill
``MjData.timer``, its profiler. MuJoCo alone leaves it unset; the ``mujoco``
Python package installs one at import, a ``clock_gettime`` per call. On the
shared 2-core Xeon of the engine-timer notebook entry (docs/notebook) those calls were 14.6 % of a
fast-mode step in ``perf`` (2026-12-15), and ``mujoco.rollout`` of the
butterfly without papilio's air took 1.41-1.66 times as long with the timer as
without it (benchmarks/compiled_speed.py).

:func:`off` clears the callback while papilio's batches step, and puts the
previous one back afterwards. Only the package's default timer is cleared: a
timer that you set with ``mujoco.set_mjcb_time`` (a Python callable or a
ctypes function) stays, so your profiling still sees papilio's flights. The
physics does not read the timer, so a flight is the same to the bit either way
(tests/test_engine_timer.py). ``MjData.timer`` counts the steps run without it
but adds no time for them.
"""

from __future__ import annotations

import ctypes
import functools
import threading
from collections.abc import Callable
from typing import TypeVar

import mujoco

from papilio import _native

_lock = threading.Lock()
_depth = 0  # nesting of off() in this process
_saved: int | None = None  # the callback that the outermost off() took away
_slot: ctypes.c_void_p | None = None
_no_slot = False  # libmujoco's symbol could not be found: off() leaves the timer alone
T = TypeVar("T")


def _callback_slot() -> ctypes.c_void_p | None:
    """libmujoco's global ``mjcb_time`` (a function pointer), as ctypes sees it;
    None where this platform's libmujoco cannot be found or does not export it."""
    global _slot, _no_slot
    if _slot is None and not _no_slot:
        try:
            library = ctypes.CDLL(str(_native._libmujoco_path()))
            _slot = ctypes.c_void_p.in_dll(library, "mjcb_time")
        except (ImportError, OSError, ValueError):
            _no_slot = True
    return _slot


def installed() -> bool:
    """Whether MuJoCo's steps call a timer now (where papilio cannot see the
    callback, whether a Python timer is set)."""
    slot = _callback_slot()
    if slot is None:
        return mujoco.get_mjcb_time() is not None
    return slot.value is not None


class _Off:
    """off()'s block (a class, not a generator: papilio.env enters one every step)."""

    __slots__ = ("slot",)

    def __enter__(self) -> None:
        global _depth, _saved
        self.slot = slot = _callback_slot()
        if slot is None:
            return
        with _lock:
            if _depth == 0:
                _saved = None
                if slot.value is not None and mujoco.get_mjcb_time() is None:
                    _saved, slot.value = slot.value, None
            _depth += 1

    def __exit__(self, *exception) -> None:
        global _depth, _saved
        slot = self.slot
        if slot is None:
            return
        with _lock:
            _depth -= 1
            if _depth == 0 and _saved is not None:
                if slot.value is None:  # unless someone set a timer meanwhile
                    slot.value = _saved
                _saved = None


def off() -> _Off:
    """Step without the mujoco package's default timer inside the block.

    Nests, and is safe to enter from several threads: the timer comes back
    when the last block ends. A timer set with ``mujoco.set_mjcb_time`` is
    left in place, and so is everything where libmujoco's ``mjcb_time``
    cannot be reached.
    """
    return _Off()


def untimed(function: Callable[..., T]) -> Callable[..., T]:
    """Decorator: run function inside :func:`off`."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with off():
            return function(*args, **kwargs)

    return wrapper
