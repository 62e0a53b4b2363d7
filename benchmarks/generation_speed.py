"""Speed of one PSO generation: 20 flights of the paper model on all cores.

Times papilio's LocalExecutor (one mujoco.batch.Batch over every core, the
network called once per 1 ms control step) on a generation of 20 random
weight vectors at the paper's dt, twice: with the paper's altitude band (the
flights end where they leave it, as in an optimisation) and with the band off,
so that all 20 flights run their full 10 s (the worst case). Run:

    .venv/bin/python benchmarks/generation_speed.py [--json FILE]
"""

import argparse
import dataclasses
import json
import os
import time

import numpy as np

from papilio.config import schema as config
from papilio.experiments import evaluation

try:
    from flight_speed import cpu_name
except ImportError:  # run from elsewhere
    import platform

    def cpu_name() -> str:
        return platform.processor() or platform.machine()


def time_generation(run_config: config.RunConfig, weights: np.ndarray) -> tuple[float, int]:
    toml = config.dumps(run_config)
    executor = evaluation.LocalExecutor(nthread=0)
    evaluation.flights_for(toml, 0)  # build the model outside the timing
    start = time.perf_counter()
    result = executor.evaluate(toml, weights, "literal")
    return time.perf_counter() - start, int(result.steps.sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args()
    weights = np.random.default_rng(0).uniform(-1, 1, (20, 25))
    paper = config.RunConfig()
    worst = dataclasses.replace(paper, flight=dataclasses.replace(paper.flight,
                                                                   altitude_limit_m=1e9))
    figures = {"date": time.strftime("%Y-%m-%d"), "machine": f"{cpu_name()},"
               f" {os.cpu_count()} CPUs"}
    for label, run_config in (("altitude_band", paper), ("full_10s", worst)):
        wall, steps = time_generation(run_config, weights)
        figures[label] = {"wall_s": wall, "steps": steps, "us_per_step": wall / steps * 1e6}
        print(f"generation of 20 flights, {label}: {wall:6.2f} s for {steps} steps"
              f" ({wall / steps * 1e6:.2f} us/step on {os.cpu_count()} cores)")
    print(f"a 20 x 100 run takes at most 100 x {figures['full_10s']['wall_s']:.1f} s ="
          f" {figures['full_10s']['wall_s'] * 100 / 60:.1f} min; the paper: ~2000 x 66 s = 37 h")
    if args.json:
        with open(args.json, "w") as file:
            json.dump(figures, file, indent=2)


if __name__ == "__main__":
    main()
