"""How a flight is run (FlightParams), what it may sum at each step (StepScore), and
why it ends: the end reasons that the Python path, the compiled drive and the tasks share."""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, Protocol

import numpy as np

from papilio import parameters
from papilio.parameters import param

# termination reasons
TIME = "time"
ALTITUDE = "altitude"
NUMERICAL = "numerical_failure"
COMPLETE = "course_complete"
"""A flight with a course ends when it has passed its last point."""

COMMAND_SHAPES = ("hold", "linear")
"""How a controller's feathering command goes to its servo within a control period
(FlightParams.command_shape)."""

MIN_DT_S = 1e-6
"""Smallest physics time step, s (the paper's is 83 times larger; the tightest
stability bound, the servos', is 2e-4 s)."""
MAX_DT_S = 0.01
"""Largest physics time step, s."""
MAX_TIME_S = 86400.0
"""Longest flight, control period or sample interval, s (a day: 1e9 steps at the
paper's time step)."""


class SimulationError(ValueError):
    """A flight parameter is invalid; the message names it."""


@dataclasses.dataclass(frozen=True)
class FlightParams:
    """How one flight is run."""

    SECTION: ClassVar[str] = "flight"
    """Its config section."""

    duration_s: float = param(10.0, unit="s", bounds=f"(0, {MAX_TIME_S}]", source="Ooe et al.",
                              plugin="duration", doc="Flight time.")
    dt_s: float = param(1e-4 / 1.2, unit="s", bounds=f"[{MIN_DT_S}, {MAX_DT_S}]",
                        source="Ooe et al. (120 000 steps per 10 s)",
                        doc="Physics time step.")
    control_dt_s: float = param(1e-3, unit="s", bounds=f"(0, {MAX_TIME_S}]",
                                plugin="control_period",
                                source="Assumption: 100 calls per wingbeat",
                                doc="Controller period; a multiple of dt_s.")
    record_dt_s: float = param(1e-3, unit="s", bounds=f"(0, {MAX_TIME_S}]",
                               source="Assumption: 100 samples per wingbeat",
                               doc="Sample interval of the stored trajectory; a multiple of dt_s.")
    altitude_limit_m: float = param(0.5, unit="m", bounds="(0, 1e9]", source="Ooe et al.",
                                    doc="A flight ends when |altitude - start| exceeds this.",
                                    plugin="altitude_limit")
    initial_pitch_rad: float = param(0.0, unit="rad", degrees=True, bounds="(-90, 90)",
                                     source="Assumption: level",
                                     doc="Body pitch at the start, nose up positive.")
    initial_velocity_m_s: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), unit="m/s", bounds="[-1e3, 1e3]", source="Assumption: at rest",
        doc="Body velocity at the start, world frame.")
    divergence_speed_m_s: float = param(
        100.0, unit="m/s", bounds="(0, 1e6]", source="Assumption", plugin="divergence_speed",
        doc="A body speed above this counts as numerical failure.")
    command_shape: str = param(
        "hold", unit="", choices=COMMAND_SHAPES, plugin="command_shape",
        source="hold: Ooe et al.'s network, whose output holds over its control period",
        doc="How each feathering command reaches its servo within the control period. hold:"
            " at once, a step every period; linear: the servo's target goes from the last"
            " command to the new one linearly across the period (reaching it as the next one"
            " starts, one period late, as the flapping's amplitude and offset always do), sent"
            " with the feed-forward of its rate. A step jolts the servo, and the Euler step"
            " loses the jolt's energy (the power budget, docs/guides/flying.md).")
    steady_after_s: float = param(
        1.0, unit="s", bounds="[0, inf)",
        source="Assumption: the cruise's start-up (its speed from 1.5 m/s, the network's first"
               " wingbeats) is over after 1 s",
        doc="The power budget of a flight (summary.json's 'power') counts the whole wingbeats"
            " that start at or after this time.")
    stroke_amplitude_rate_per_s: float = param(
        math.inf, unit="1/s", bounds="(0, inf)", unbounded=(math.inf,), plugin="stroke_rate",
        source="Assumption for studies: 10 /s, the whole 0.6-1.6 range in one 10 Hz wingbeat",
        doc="The most a controller's flapping amplitude factor changes per second; inf: each"
            " control step may jump to any factor. A command beyond it is met over as many"
            " control steps as it takes. Without a limit, a controller's first command reshapes"
            " the stroke within one control step (on the swallowtail, amplitude 1.6 from the"
            " curve's 1 moves the target 30 deg in 1 ms), and the flight's track then depends on"
            " the time step up to 66 times more than an unmodulated flight's"
            " (docs/guides/fast-mode.md).")
    stroke_offset_rate_rad_s: float = param(
        math.inf, unit="rad/s", degrees=True, bounds="(0, inf)", unbounded=(math.inf,),
        plugin="stroke_rate",
        source="Assumption: as stroke_amplitude_rate_per_s",
        doc="The same for the flapping offset. The joint's range comes first: where a growing"
            " amplitude would take the stroke out of the joint, the offset moves further than"
            " this to keep it in.")

    def steps(self, interval_s: float, name: str) -> int:
        """interval_s as a whole number of physics steps; raises if it is not one."""
        steps = round(interval_s / self.dt_s)
        if steps < 1 or not math.isclose(steps * self.dt_s, interval_s, rel_tol=1e-6):
            raise SimulationError(
                f"flight.{name} ({interval_s} s) must be a whole multiple of flight.dt_s"
                f" ({self.dt_s} s)")
        return steps

    def validate(self) -> None:
        parameters.check(self, self.SECTION, SimulationError)
        self.steps(self.control_dt_s, "control_dt_s")
        self.steps(self.record_dt_s, "record_dt_s")
        if self.duration_s < self.record_dt_s:
            raise SimulationError(f"flight.duration_s must be at least flight.record_dt_s"
                                  f" ({self.record_dt_s} s), got {self.duration_s}")

    @property
    def nstep(self) -> int:
        return max(1, round(self.duration_s / self.dt_s))

    @property
    def nsample(self) -> int:
        """Samples of a flight's record, the start included."""
        return self.nstep // round(self.record_dt_s / self.dt_s) + 1

    def sample_bytes(self, nq: int, nv: int) -> int:
        """Bytes one flight's samples take in memory (an upper bound of what
        trajectory.npz holds uncompressed): float64 qpos, qvel and 22 numbers of
        time, track, velocity, angles, commands, stroke modulation and force per
        sample."""
        return self.nsample * 8 * (nq + nv + 22)


class StepScore(Protocol):
    """Per-step terms of a flight score, from the centre-of-mass track."""

    def __call__(self, forward_m: np.ndarray, altitude_m: np.ndarray) -> np.ndarray:
        """Centre-of-mass x and z relative to the start after each of k steps of m
        flights, (m, k) each -> (m, k) terms."""
        ...
