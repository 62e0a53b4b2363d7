"""How much of a fast-mode optimisation's H survives at the paper's time step.

Flies an optimize run's best network once more on the Python path: with the
run's own settings, at the paper's dt with the run's servos, in the paper-dt
mode (the paper's dt and papilio's default 1e4 rad/s servos), converged
(a quarter of the paper's dt, the default servos) and at a quarter of the
paper's dt with the run's servos, and prints H of each
against the optimiser's best (for a run trained on task.training_courses or
task.training_starts, the mean H over those, as the optimiser scored it). The
flights at the paper's dt and at a quarter of it take the paper's numerics: the
step's own pose and no momentum hold, whatever corrections the run's fast mode
had (papilio.config.fast).

    .venv/bin/python studies/fast_replay.py RUN_DIR [RUN_DIR ...] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

import numpy as np

from papilio.config import schema as config, fast
from papilio.experiments import evaluation, optimization
from papilio.physics import model
from papilio.runs import folders as runs
from papilio.tasks import fitness

PAPER_DT_S = fitness.PAPER_DT_S


def replay(run_dir: pathlib.Path) -> dict:
    run_config = config.load(run_dir / runs.CONFIG)
    weights = optimization.load_weights(run_dir, run_config.controller)
    variant = run_config.optimize.fitness
    best = json.loads((run_dir / "summary.json").read_text())["final_best_H"]
    uncorrected = dataclasses.replace(run_config,
                                      aero=fast.corrected(run_config.aero, on=False))

    def at(dt_s: float, servo: model.ServoParams | None = None) -> config.RunConfig:
        return dataclasses.replace(uncorrected, flight=dataclasses.replace(
            run_config.flight, dt_s=dt_s), servo=servo or run_config.servo)

    settings = {
        "own settings": run_config,
        "paper dt, the run's servos": at(PAPER_DT_S),
        "paper-dt mode": at(PAPER_DT_S, model.ServoParams()),
        "converged (paper dt / 4)": at(PAPER_DT_S / 4, model.ServoParams()),
        "paper dt / 4, the run's servos": at(PAPER_DT_S / 4),
    }
    result = {"run": str(run_dir), "fitness": variant, "optimiser_best_H": best}
    # without training conditions: the run's own course, if any, and its own start
    rows, points, velocities, _ = evaluation.training_flights(run_config, weights[None])
    for label, settings_config in settings.items():
        _, h = evaluation.fly_weights(config.dumps(settings_config), rows, variant,
                                      nthread=1, course_points=points,
                                      start_velocity_m_s=velocities)
        h = float(np.mean(h))
        result[label] = {"H": h, "ratio": h / best}
        print(f"{run_dir}: {label:30s} H {h:.6g} ({h / best:.3f} of the best)")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=pathlib.Path, nargs="+")
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args()
    results = [replay(run) for run in args.runs]
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
