"""The figures of the tasks guide (docs/guides/tasks.md): a waypoint flight seen from above, and the
gust flights' altitude and sideways deviation against time.

    .venv/bin/python studies/tasks/figures.py --course RUN_DIR --gust RUN_DIR [RUN_DIR ...]
        [--out docs/figures]

RUN_DIR: `papilio fly` (or optimize) run folders; the course run's points come
from its config, their pass times from its summary.
"""

from __future__ import annotations

import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from papilio.config import schema as config
from papilio.runs import replay  # noqa: E402
from papilio.runs import folders as runs


def course_figure(run_dir: pathlib.Path, out: pathlib.Path) -> None:
    flight = replay.load(run_dir)
    with np.load(run_dir / runs.TRAJECTORY) as arrays:
        com = arrays["com_m"]
    com = com[np.isfinite(com[:, 0])]
    start = flight.com_track(np.zeros(1))[0]
    points = flight.targets_m - start
    figure, axes = plt.subplots(figsize=(5.5, 5))
    axes.plot(com[:, 0], com[:, 1], color="#d9402a", lw=1.2, label="centre of mass")
    for k, point in enumerate(points):
        passed = flight.reached_s is not None and np.isfinite(flight.reached_s[k])
        axes.add_patch(plt.Circle(point[:2], flight.target_radius_m, alpha=0.35,
                                  color="#33bf4d" if passed else "#f28c1a"))
        label = f"{k + 1}" + (f": {flight.reached_s[k]:.2f} s" if passed else ": missed")
        axes.annotate(label, point[:2], textcoords="offset points", xytext=(8, 8))
    axes.set_aspect("equal")
    axes.set_xlabel("x (forward), m")
    axes.set_ylabel("y (left), m")
    axes.set_title(f"{run_dir.name}: the course seen from above")
    axes.legend(loc="lower right")
    figure.tight_layout()
    figure.savefig(out / "waypoints.png", dpi=120)


def gust_figure(run_dirs: list[pathlib.Path], out: pathlib.Path) -> None:
    figure, (altitude, sideways) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for run_dir in run_dirs:
        run_config = config.load(run_dir / runs.CONFIG)
        with np.load(run_dir / runs.TRAJECTORY) as arrays:
            time, com = arrays["time_s"], arrays["com_m"]
        gust = run_config.aero.gust
        label = f"{run_dir.name}: gust {list(gust.velocity_m_s)} m/s"
        altitude.plot(time, com[:, 2], lw=1, label=label)
        sideways.plot(time, com[:, 1], lw=1, label=label)
        for axes in (altitude, sideways):
            axes.axvspan(gust.start_s, gust.start_s + gust.duration_s, color="0.9")
    for axes, name in ((altitude, "altitude"), (sideways, "sideways (y)")):
        axes.axhline(0.1, color="0.5", lw=0.6, ls="--")
        axes.axhline(-0.1, color="0.5", lw=0.6, ls="--")
        axes.set_ylabel(f"{name}, m")
    sideways.set_xlabel("time, s (grey: the gust)")
    altitude.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(out / "gust.png", dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--course", type=pathlib.Path, required=True)
    parser.add_argument("--gust", type=pathlib.Path, nargs="+", required=True)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("docs/figures"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    course_figure(args.course, args.out)
    gust_figure(args.gust, args.out)


if __name__ == "__main__":
    main()
