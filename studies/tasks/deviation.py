"""How far a flight strays from level, straight flight, before, during and after a gust.

Reads a `papilio fly` run folder (its trajectory.npz and config.toml) and
prints the largest altitude and sideways deviation of the body's centre of mass
from its start over the whole flight, the sideways deviation at the end, and
the gust's window:

    .venv/bin/python studies/tasks/deviation.py RUN_DIR [RUN_DIR ...] [--json F]
"""

from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np

from papilio.config import schema as config
from papilio.runs import folders as runs


def deviation(run_dir: pathlib.Path) -> dict:
    run_config = config.load(run_dir / runs.CONFIG)
    with np.load(run_dir / runs.TRAJECTORY) as arrays:
        time, com = arrays["time_s"], arrays["com_m"]
    valid = np.isfinite(com[:, 0])
    time, com = time[valid], com[valid]
    gust = run_config.aero.gust
    after = time >= gust.start_s + gust.duration_s
    result = {"run": str(run_dir), "gust": gust.kind, "gust_velocity_m_s": list(gust.velocity_m_s),
              "flown_s": float(time[-1]),
              "max_altitude_deviation_m": float(np.abs(com[:, 2]).max()),
              "max_sideways_deviation_m": float(np.abs(com[:, 1]).max()),
              "final_sideways_m": float(com[-1, 1]),
              "max_sideways_after_gust_m": float(np.abs(com[after, 1]).max()) if after.any()
              else None}
    print(json.dumps(result))
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=pathlib.Path, nargs="+")
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args()
    results = [deviation(run) for run in args.runs]
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
