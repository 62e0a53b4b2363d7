"""Where a run's best network keeps its H: its own flight at each step, with and without the
fast mode's corrections.

Flies an optimize run's best network on the compiled path (papilio.drive) over the run's
training conditions, at 6, 4, 3, 2 and 1 paper steps, each with the corrections of the step
(papilio.config.fast: the midpoint pose, the momentum hold) and without them, the run's servos
throughout, and prints the mean H of each. A network whose H falls between two steps, or
with the corrections off, flies at the edge of a cliff that the step or the corrections
decide (docs/guides/fast-mode.md):

    .venv/bin/python studies/step_cliff.py RUN_DIR [RUN_DIR ...] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

from papilio.config import schema as config, fast
from papilio.experiments import evaluation, optimization
from papilio.runs import folders as runs
from papilio.tasks import fitness

MULTIPLES = (6, 4, 3, 2, 1)
"""The steps flown, in paper steps (each divides the 1 ms control period)."""


def cliff(run_dir: pathlib.Path) -> list[dict]:
    run_config = config.load(run_dir / runs.CONFIG)
    weights = optimization.load_weights(run_dir, run_config.controller)
    rows = []
    for multiple in MULTIPLES:
        for corrected in (True, False):
            settings = dataclasses.replace(
                run_config,
                flight=dataclasses.replace(run_config.flight,
                                           dt_s=multiple * fitness.PAPER_DT_S),
                aero=fast.corrected(run_config.aero, on=corrected))
            toml = config.dumps(settings)
            flights, points, velocities, _ = evaluation.training_flights(settings, weights[None])
            record = evaluation.compiled_for(toml, settings.optimize.fitness, 0).run(
                flights, course_points=points, start_velocity_m_s=velocities)
            h = float(evaluation.fitness_for(toml, settings.optimize.fitness)
                      .flight_fitness(record).mean())
            rows.append({"run": str(run_dir), "dt_multiple": multiple, "corrected": corrected,
                         "H": h, "steps": record.steps.tolist()})
            print(f"{run_dir}: {multiple} paper steps, {'corrected' if corrected else 'plain':9s}"
                  f" H {h:.4g}", flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=pathlib.Path)
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args()
    rows = [row for run in args.runs for row in cliff(run)]
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
