"""How far the compiled and the Python paths' flights of one network drift apart.

Both paths compute the same flight: the same model, the same formulas, the
same start. They do not compute it in the same order of operations (the
network's sums, the feathering's ramp, the quaternions of the inputs), so
they agree to rounding at the start. This study flies a run's network once on
each path (the compiled one as a standalone model stepped by mj_step, the
Python one through Flights.run) and prints the distance between their body
positions over time, and the time each power of ten of it is first reached.

    .venv/bin/python studies/path_divergence.py [RUN_DIR] [--duration S] [--fast] [--json F]

RUN_DIR defaults to the shipped cruise network (papilio fly --weights cruise).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

import mujoco
import numpy as np

from papilio.compiled import drive
from papilio.config import factory, fast as fast_mode
from papilio.config import schema as config
from papilio.experiments import optimization
from papilio.control import networks
from papilio.runs import folders as runs


def fly(run_dir: pathlib.Path, duration_s: float, fast: bool) -> dict:
    run_config = config.load(run_dir / runs.CONFIG)
    run_config = dataclasses.replace(run_config, flight=dataclasses.replace(
        run_config.flight, duration_s=duration_s))
    if fast:
        run_config = fast_mode.apply(run_config)
    weights = optimization.load_weights(run_dir, run_config.controller)
    butterfly, curve = factory.build(run_config)
    record = factory.flights_of(run_config, butterfly, curve).run(
        1, factory.controller_of(run_config, weights))
    python_qpos = record.qpos[0]
    every = int(round(run_config.flight.record_dt_s / run_config.flight.dt_s))

    standalone = drive.standalone(butterfly, curve, run_config, weights).model
    data = mujoco.MjData(standalone)
    mujoco.mj_resetDataKeyframe(standalone, data, standalone.key(drive.START_KEY).id)
    compiled_qpos = np.full_like(python_qpos, np.nan)
    for step in range(every * (len(python_qpos) - 1) + 1):
        if step % every == 0:
            compiled_qpos[step // every] = data.qpos
        mujoco.mj_step(standalone, data)
    lived = np.isfinite(python_qpos[:, 0]) & np.isfinite(compiled_qpos[:, 0])
    time_s = record.time_s[lived]
    gap_m = np.linalg.norm(python_qpos[lived, :3] - compiled_qpos[lived, :3], axis=1)
    first = {}
    for power in range(-16, 0):
        reached = np.flatnonzero(gap_m >= 10.0**power)
        if len(reached):
            first[f"1e{power}"] = float(time_s[reached[0]])
    return {"run": str(run_dir), "fast": fast, "dt_s": run_config.flight.dt_s,
            "duration_s": duration_s, "time_s": time_s[::10].tolist(),
            "gap_m": gap_m[::10].tolist(), "first_time_s": first,
            "final_gap_m": float(gap_m[-1])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=pathlib.Path, nargs="?")
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--fast", action="store_true")
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args()
    run_dir = args.run or networks.resolve("cruise")
    result = fly(run_dir, args.duration, args.fast)
    for gap, time in result["first_time_s"].items():
        print(f"{run_dir}: the paths' body positions {gap} m apart from t = {time:.4f} s")
    print(f"after {args.duration:g} s: {result['final_gap_m']:.3g} m")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
