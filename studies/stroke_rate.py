"""How a stroke reshaped within one control step makes the flight depend on the step.

A controller that modulates the flapping (flap_amplitude, flap_offset) has its
first command met within the first control step: amplitude 1.6 from the
curve's 1 at the top of the swallowtail's stroke moves the wing's target 30 deg
in that millisecond, at 30 000 deg/s. This script flies the swallowtail with such a
controller (feathering 0, a fixed amplitude factor asked from the start) at
the paper's dt and at 2, 3 and 4 times it (3 and 4: the fast mode's steps
until 2026-12-15 and 2026-12-20), and at the fast mode's six times it with its
corrections of the step, the fast mode's 3000 rad/s servos, with the stroke's
reshaping unlimited and limited (flight.stroke_amplitude_rate_per_s), and
prints the largest distance of the body's centre of mass from that of the same
flight at a quarter of the paper's dt over the first 0.1 s and 0.3 s, and of
its pitch over 0.1 s:

    .venv/bin/python studies/stroke_rate.py [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

import numpy as np

from papilio.config import schema as config, fast
from papilio.config import factory
from papilio.control import signals
from papilio.tasks import fitness

PAPER_DT_S = fitness.PAPER_DT_S
FACTORS = (0.6, 1.0, 1.3, 1.6)
"""The amplitude factors asked: the cruise study's range 0.6-1.6 and two within."""
RATES_PER_S = (np.inf, 10.0)
"""Unlimited, and the cruise study's limit (the whole 0.6-1.6 range in one 10 Hz wingbeat)."""


class FixedStroke:
    """Feathering 0 and one amplitude factor for every flight, from the start."""

    closed_loop = True

    def __init__(self, factor: float):
        self.factor = factor

    def __call__(self, observation: signals.Observation) -> signals.Command:
        n = len(observation.flight)
        return signals.Command(np.zeros(n), np.full(n, self.factor), np.zeros(n))


def flight(dt_s: float, factor: float, amplitude_rate_per_s: float,
           duration_s: float = 0.3, corrected: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The swallowtail's centre of mass (m) and pitch (rad) every 1 ms, the
    amplitude factor asked from the start, with the fast mode's servos (and its
    corrections of the step, if corrected)."""
    table = {"preset": "swallowtail", "flight": {
        "dt_s": dt_s, "duration_s": duration_s, "record_dt_s": dt_s * round(1e-3 / dt_s),
        "altitude_limit_m": 1e9, "stroke_amplitude_rate_per_s": amplitude_rate_per_s},
        "servo": {"natural_frequency_rad_s": fast.FAST_SERVO_RAD_S}}
    run = config.from_dict(table)
    if corrected:
        run = dataclasses.replace(run, aero=fast.corrected(run.aero))
    butterfly, curve = factory.build(run)
    record = factory.flights_of(run, butterfly, curve, nthread=1).run(
        1, FixedStroke(factor))
    return record.com_m[0], record.pitch_rad[0]


def errors(factor: float, amplitude_rate_per_s: float, multiples=(1, 2, 3, 4),
           corrected: bool = False) -> list[dict]:
    """Each step's track and pitch errors against a quarter of the paper's dt
    (uncorrected); corrected: the steps with the fast mode's corrections."""
    com_ref, pitch_ref = flight(PAPER_DT_S / 4, factor, amplitude_rate_per_s)
    rows = []
    for multiple in multiples:
        com, pitch = flight(PAPER_DT_S * multiple, factor, amplitude_rate_per_s,
                            corrected=corrected)
        gap = np.linalg.norm(com - com_ref, axis=1)
        rows.append({"factor": factor, "amplitude_rate_per_s": amplitude_rate_per_s,
                     "dt_multiple": multiple, "corrected": corrected,
                     "track_mm_0.1s": 1e3 * gap[:101].max(),
                     "track_mm_0.3s": 1e3 * gap.max(),
                     "pitch_deg_0.1s": float(np.degrees(np.abs(pitch - pitch_ref)[:101].max()))})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args()
    rows = []
    for rate in RATES_PER_S:
        for factor in FACTORS:
            for row in (errors(factor, rate)
                        + errors(factor, rate, (fast.FAST_MULTIPLE,), corrected=True)):
                rows.append(row)
                print(f"rate {rate:g}/s, amplitude {factor}, dt x{row['dt_multiple']}"
                      f"{', corrected' if row['corrected'] else ''}:"
                      f" track {row['track_mm_0.1s']:.2f} mm (0.1 s),"
                      f" {row['track_mm_0.3s']:.1f} mm (0.3 s),"
                      f" pitch {row['pitch_deg_0.1s']:.2f} deg (0.1 s)", flush=True)
    if args.json:  # an unlimited rate as null: JSON has no infinity
        args.json.write_text(json.dumps(
            [{**row, "amplitude_rate_per_s": None if np.isinf(row["amplitude_rate_per_s"])
              else row["amplitude_rate_per_s"]} for row in rows], indent=1))


if __name__ == "__main__":
    main()
