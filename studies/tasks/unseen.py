"""A waypoints network on courses it never saw: success rate and miss distance.

Flies an optimize run's best network over COURSES random courses drawn from
another seed than its training courses (papilio.flight.course.draws), on the
compiled path with the run's own settings and, as a check of how much the result
depends on the numerics, on the Python path (the same flight to rounding at its
start, which a turning flight then grows: studies/path_divergence.py) and on the
compiled path at the paper's dt (the run's servos); a course counts as done when
all its points are passed, each within the task's radius. The miss distance of a
course is the closest approach to the first point it did not pass (0 when done).

    .venv/bin/python studies/tasks/unseen.py RUN_DIR [--seed 1000] [--courses 20] [--json F]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

import numpy as np

from papilio.config import schema as config
from papilio.config import factory
from papilio.control import controllers
from papilio.experiments import evaluation, optimization
from papilio.flight import course
from papilio.flight.record import DISCARD
from papilio.runs import folders as runs
from papilio.tasks import fitness


def fly(run_dir: pathlib.Path, seed: int, count: int) -> dict:
    run_config = config.load(run_dir / runs.CONFIG)
    if run_config.task.name != "waypoints":
        raise SystemExit(f"{run_dir} was trained for task {run_config.task.name!r}, not"
                         " waypoints")
    weights = optimization.load_weights(run_dir, run_config.controller)
    if seed == run_config.task.course_seed and run_config.task.training_courses:
        raise SystemExit(f"seed {seed} draws the run's own training courses: choose another")
    points = course.draws(seed, count, len(run_config.task.targets_m),
                          run_config.task.course_shape)
    toml = config.dumps(run_config)
    paper_dt = config.dumps(dataclasses.replace(run_config, flight=dataclasses.replace(
        run_config.flight, dt_s=fitness.PAPER_DT_S)))
    rows = np.repeat(weights[None], count, axis=0)
    score = evaluation.fitness_for(toml, "waypoints")
    result = {"run": str(run_dir), "seed": seed, "courses": count}
    butterfly, curve = factory.build(run_config)
    flights = factory.flights_of(run_config, butterfly, curve)
    paths = {
        "compiled": lambda: evaluation.compiled_for(toml, "waypoints", 0).run(
            rows, course_points=points),
        "python": lambda: flights.run(count, controllers.make(
            run_config.controller, rows, butterfly.butterfly.feather_range_rad),
            sink=DISCARD, course_points=points),
        "paper_dt": lambda: evaluation.compiled_for(paper_dt, "waypoints", 0).run(
            rows, course_points=points),
    }
    for name, run in paths.items():
        record = run()
        terms = score.factors(record)
        done = terms["passed"] == len(run_config.task.targets_m)
        miss = np.where(done, 0.0, terms["closest_m"])
        result[name] = {
            "done": int(done.sum()), "success_rate": float(done.mean()),
            "median_miss_m": float(np.median(miss)),
            "passed": terms["passed"].tolist(), "miss_m": miss.tolist(),
            "H": score.flight_fitness(record).tolist()}
        print(f"{run_dir} ({name}): {done.sum()} of {count} unseen courses done"
              f" ({done.mean():.0%}), median miss {np.median(miss) * 1000:.0f} mm,"
              f" points passed {terms['passed'].tolist()}")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=pathlib.Path)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--courses", type=int, default=20)
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args()
    result = fly(args.run, args.seed, args.courses)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
