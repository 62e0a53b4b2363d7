"""The fast mode: the largest time step whose errors stay inside stated bounds.

``--fast`` (``fly``, ``optimize``) runs a config at FAST_DT_S, six times the
paper's time step (two steps per 1 ms control period), with servos of
FAST_SERVO_RAD_S (the default 1e4 rad/s servos are unstable above
dt = 2 / wn = 2e-4 s) and two corrections of semi-implicit Euler in papilio.aero
(FAST_POSE, FAST_MOMENTUM), and evaluates optimisations on the compiled path
(papilio.drive). The paper-dt mode stays the default, for reproduction.

The bounds, each against a flight at a quarter of the paper's step
(studies/convergence.py measures them for every setting; tests/test_fast.py
holds the fast mode to them):

  - the wingbeat-averaged aerodynamic force with the body held within 1 % of
    the weight, a fifth of the 5 % that the cruise targets allow the vertical
    force;
  - the spurious net force of flapping in vacuum (a first-order error of the
    step, always downward under Euler) within 1 % of the weight, the same;
  - the body's track over the first 0.1 s within 1 mm (3 % of a wing's mean
    chord);
  - the shipped cruise network's fitness H within 5 %.

The two corrections (measured on 2026-12-20, docs/guides/fast-mode.md):

  - pose "midpoint": Euler's velocity is the mean over the last step, so the
    air meets each body turned back by half a step of its angular velocity.
    On the step's own pose, the held-body force's error grows with the step,
    1.38 % of the weight at six paper steps; on the midpoint pose it is 0.24 %.
  - momentum: Euler in joint coordinates does not conserve the linear momentum
    of a flapping body; each step papilio.aero applies the last step's miss back
    as a force at the centre of mass. The vacuum bias, -1.48 % of g at six
    paper steps, becomes +0.004 %.

At FAST_DT_S the four are 0.24 %, 0.004 %, 0.86 mm and -1.6 % on the ooe2009
butterfly (0.05 %, 0.000 %, 0.38 mm on the swallowtail). Without the
corrections six paper steps break the force, vacuum and track bounds (1.38 %,
1.48 %, 1.29 mm), and twelve (one step a control period, 1000 rad/s servos)
break the force and track bounds even with them (1.36 %, 1.05 mm). Up to
2026-12-15 the fast mode ran at three times the paper's step, and up to
2026-12-20 at four times it, without the corrections (0.91 %, 0.98 %, 0.85 mm,
4.3 %); a run's config.toml keeps the step and the corrections it ran with.

The bounds were measured on the curve's own stroke. A controller that reshapes
the stroke (flap_amplitude, flap_offset) within one control step breaks them
(studies/stroke_rate.py): with the stroke's rate limited
(flight.stroke_amplitude_rate_per_s = 10 /s) the track stays within its bound;
unlimited_stroke() tells such a config, and the command line warns of it.

In the runs measured, the limit decided whether an optimisation done in the
fast mode keeps its H at the paper's dt (studies/fast_replay.py). Without it, the cruise
study's networks, which ask for a reshaped stroke from their first command,
kept 0.1-99 % of it (most of them under 76 %), scored from one start or
several; with it (studies/cruise/limited.toml, robust_limited.toml) every run
measured kept at least 96 % at the earlier three- and four-paper-step fast
modes. At six paper steps with the corrections, the robust run keeps 101 % and
one of three single-start runs 99 %, but the two others keep 55 % and 58 %:
their networks lose their flight between three paper steps and two, or without
the corrections at any step (studies/step_cliff.py, docs/guides/fast-mode.md). Check a
network at a smaller step before trusting it: a 10 s flight is chaotic, and an
optimiser finds flights at the edge of cliffs.

Strokes reshaped every 1 ms without a rate limit (the gymnasium environment's
random actions) also blow an occasional flight up at FAST_DT_S: 3.5 per million
env steps, none at four paper steps (studies/random_strokes.py); such a flight
ends as a numerical failure.
"""

from __future__ import annotations

import dataclasses
import math

from papilio.config import schema as config
from papilio.physics import aero
from papilio.tasks import fitness

FAST_MULTIPLE = 6
"""The fast mode's time step in paper steps."""
FAST_DT_S = FAST_MULTIPLE * fitness.PAPER_DT_S
"""The fast mode's time step, s (5e-4: 2 steps per 1 ms control period)."""
FAST_SERVO_RAD_S = 3000.0
"""The fast mode's servo natural frequency, rad/s: 48 times the wingbeat's
63 rad/s, and dt wn = 1.5, inside the explicit bound dt wn < 2."""
FAST_POSE = "midpoint"
"""The pose that the air meets in the fast mode (aero.AeroParams.pose)."""
FAST_MOMENTUM = True
"""Whether the fast mode holds the butterfly's momentum (aero.AeroParams.momentum)."""

BOUNDS = {
    "force_error_of_weight": 0.01,
    "vacuum_bias_of_g": 0.01,
    "track_error_mm_0.1s": 1.0,
    "cruise_H_change": 0.05,
}
"""The fast mode's error bounds (module docstring)."""


def unlimited_stroke(run_config: config.RunConfig) -> bool:
    """Whether run_config's controller reshapes the stroke with no rate limit on
    some part it sets, where the fast mode's bounds do not hold (module docstring)."""
    sets, flight = run_config.controller.output_kinds, run_config.flight
    return (("flap_amplitude" in sets and math.isinf(flight.stroke_amplitude_rate_per_s))
            or ("flap_offset" in sets and math.isinf(flight.stroke_offset_rate_rad_s)))


def corrected(aero_params: aero.AeroParams, on: bool = True) -> aero.AeroParams:
    """aero_params with the fast mode's corrections of the step (FAST_POSE,
    FAST_MOMENTUM), or without either (on=False: the paper's numerics)."""
    if not on:
        return dataclasses.replace(aero_params, pose="step", momentum=False)
    return dataclasses.replace(aero_params, pose=FAST_POSE, momentum=FAST_MOMENTUM)


def apply(run_config: config.RunConfig) -> config.RunConfig:
    """run_config in the fast mode: FAST_DT_S, FAST_SERVO_RAD_S, the corrections,
    compiled evaluation."""
    fast = dataclasses.replace(
        run_config,
        flight=dataclasses.replace(run_config.flight, dt_s=FAST_DT_S),
        aero=corrected(run_config.aero),
        servo=dataclasses.replace(run_config.servo, natural_frequency_rad_s=FAST_SERVO_RAD_S),
        optimize=dataclasses.replace(run_config.optimize, compiled=True))
    fast.validate()
    return fast
