"""The fast mode: the largest time step whose errors stay inside stated bounds.

``--fast`` (``fly``, ``optimize``) runs a config at FAST_DT_S, four times the
paper's time step (three steps per 1 ms control period), with servos of
FAST_SERVO_RAD_S (the default 1e4 rad/s servos are unstable above
dt = 2 / wn = 2e-4 s), and evaluates optimisations
on the compiled path (papilio.drive). The paper-dt mode stays the default, for
reproduction.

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

At the paper's own step the four are 0.16 %, 0.25 %, 0.19 mm and 6 % (the
last with the 1e4 rad/s servos, whose 1 ms feathering jumps the step barely
resolves; 0.8 % with 3000 rad/s servos); at FAST_DT_S 0.91 %, 0.98 %,
0.85 mm and 4.3 % on the ooe2009 butterfly (0.42 %, 0.10 %, 0.37 mm and
4.3 % on the swallowtail). The step must divide the 1 ms control period, so
the next one up, six times the paper's, is the next candidate, and it breaks
the force and vacuum bounds (1.4 %, 1.5 %). Up to 2026-12-15 the fast mode
ran at three times the paper's step (0.67 %, 0.74 %, 0.63 mm, 3.1 %), the
largest that the study had then tried; a run's config.toml keeps the step it
ran at.

The bounds were measured on the curve's own stroke. A controller that reshapes
the stroke (flap_amplitude, flap_offset) within one control step breaks them:
amplitude 1.6 asked from the start moves the track 18 mm from the converged
one in 0.1 s at FAST_DT_S (4.8 mm at the paper's dt). With the stroke's rate
limited (flight.stroke_amplitude_rate_per_s = 10 /s) the same flight is 0.39 mm
off, as the unmodulated one is 0.37 mm (studies/stroke_rate.py);
unlimited_stroke() tells such a config, and the command line warns of it.

In the runs measured, the limit decided whether an optimisation done in the
fast mode keeps its H at the paper's dt (studies/fast_replay.py). Without it, the cruise
study's networks, which ask for a reshaped stroke from their first command,
kept 0.1-99 % of it (most of them under 76 %), scored from one start or
several; with it (studies/cruise/limited.toml, robust_limited.toml) every run
measured keeps at least 96 %, at the earlier three-paper-step fast mode and at
this one (README "Fast mode"). Check a network at a
smaller step before trusting it all the same: a 10 s flight is chaotic, and
one flight of several may part from its trained path.
"""

from __future__ import annotations

import dataclasses
import math

from papilio import config, fitness

FAST_MULTIPLE = 4
"""The fast mode's time step in paper steps."""
FAST_DT_S = FAST_MULTIPLE * fitness.PAPER_DT_S
"""The fast mode's time step, s (3.3e-4: 3 steps per 1 ms control period)."""
FAST_SERVO_RAD_S = 3000.0
"""The fast mode's servo natural frequency, rad/s: 48 times the wingbeat's
63 rad/s, and dt wn = 1.0, inside the explicit bound dt wn < 2."""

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


def apply(run_config: config.RunConfig) -> config.RunConfig:
    """run_config in the fast mode: FAST_DT_S, FAST_SERVO_RAD_S, compiled evaluation."""
    fast = dataclasses.replace(
        run_config,
        flight=dataclasses.replace(run_config.flight, dt_s=FAST_DT_S),
        servo=dataclasses.replace(run_config.servo, natural_frequency_rad_s=FAST_SERVO_RAD_S),
        optimize=dataclasses.replace(run_config.optimize, compiled=True))
    fast.validate()
    return fast
