"""A follow network on moving targets it never saw: how close it keeps, and for how long.

Flies an optimize run's best network (or a shipped network, --weights follow) over
PATHS random paths of each kind (papilio.flight.course.draw_paths, sway and wander,
another seed than its training paths) on the Python path with the run's settings,
keeping the samples, and reports the distance from the body's centre of mass to the
target at each 1 ms sample while the flight lasts (mean, median, the mean from
SETTLED_S on, once the butterfly has closed the start's lead, the share of the
flight time within 0.1 and 0.2 m), its H and how the flights end; the same on the
compiled path (H only: the same flights to rounding), and, as a baseline, the
flapping curve alone (no network) on the same paths.

    .venv/bin/python studies/tasks/follow.py RUN_DIR [--seed 1000] [--paths 20] [--json F]
        [--figure docs/figures/follow.png]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

import numpy as np

from papilio.config import factory
from papilio.config import schema as config
from papilio.control import controllers, networks
from papilio.experiments import evaluation, optimization
from papilio.flight import course
from papilio.runs import folders as runs

SETTLED_S = 1.0
"""From when a flight's distance counts as settled, s: the target starts 0.3 m ahead."""


def distances(record, points: np.ndarray, interval_s: float) -> np.ndarray:
    """(n, S) the distance to the target at each sample, m (NaN after a flight's end)."""
    times = np.broadcast_to(record.time_s, record.com_m.shape[:2])
    return np.linalg.norm(record.com_m - course.target_at(points, interval_s, times), axis=-1)


def figures(record, points: np.ndarray, interval_s: float, duration_s: float, h) -> dict:
    """The distance's figures over the flights of record (one per path of points), their
    H (h) and ends; the shares of the flight time duration_s count the samples within."""
    d = distances(record, points, interval_s)
    sample_s = record.time_s[1] - record.time_s[0]
    within = {f"time_within_{int(r * 1000)}mm": float(np.mean(np.sum(d <= r, axis=1)
                                                              * sample_s / duration_s))
              for r in (0.1, 0.2)}
    settled = d[:, record.time_s >= SETTLED_S]
    return {"mean_distance_m": float(np.nanmean(d)),
            "mean_distance_settled_m": (float(np.nanmean(settled)) if np.isfinite(settled).any()
                                        else None),
            "median_distance_m": float(np.nanmedian(d)),
            "final_distance_m": float(np.median([row[np.isfinite(row)][-1] for row in d])),
            **within, "mean_H": float(np.mean(h)), "H": [float(v) for v in h],
            "ends": {reason: record.terminated.count(reason)
                     for reason in sorted(set(record.terminated))},
            "mean_time_flown_s": float(np.mean(record.sim_time_s))}


def fly(run_dir: pathlib.Path, seed: int, count: int) -> tuple[dict, dict]:
    run_config = config.load(run_dir / runs.CONFIG)
    if run_config.task.name != "follow":
        raise SystemExit(f"{run_dir} was trained for task {run_config.task.name!r}, not follow")
    if seed == run_config.task.course_seed and run_config.task.training_courses:
        raise SystemExit(f"seed {seed} draws the run's own training paths: choose another")
    weights = optimization.load_weights(run_dir, run_config.controller)
    toml = config.dumps(run_config)
    butterfly, curve = factory.build(run_config)
    flights = factory.flights_of(run_config, butterfly, curve)
    score = factory.fitness_of(run_config)
    rows = np.repeat(weights[None], count, axis=0)
    network = controllers.make(run_config.controller, rows, butterfly.butterfly.feather_range_rad)
    duration, interval = run_config.flight.duration_s, run_config.task.follow_interval_s
    result, tracks = {"run": str(run_dir), "seed": seed, "paths": count}, {}
    for kind in course.PATH_KINDS:
        shape = dataclasses.replace(run_config.task.path_shape, kind=kind)
        points = course.draw_paths(seed, count, shape)
        python = flights.run(count, network, score=score, course_points=points)
        compiled = evaluation.compiled_for(toml, "follow", 0).run(rows, course_points=points)
        alone = flights.run(count, score=score, course_points=points)
        result[kind] = {
            "python": figures(python, points, interval, duration, score.flight_fitness(python)),
            "compiled_mean_H": float(np.mean(score.flight_fitness(compiled))),
            "compiled_ends": {r: compiled.terminated.count(r) for r in set(compiled.terminated)},
            "flapping_only": figures(alone, points, interval, duration,
                                     score.flight_fitness(alone))}
        tracks[kind] = (python, alone, points)
        got, base = result[kind]["python"], result[kind]["flapping_only"]
        print(f"{kind}: mean distance {got['mean_distance_m'] * 1000:.0f} mm (flapping only"
              f" {base['mean_distance_m'] * 1000:.0f}), from {SETTLED_S:g} s on"
              f" {got['mean_distance_settled_m'] * 1000:.0f} mm, median"
              f" {got['median_distance_m'] * 1000:.0f} mm, within 0.1 m"
              f" {got['time_within_100mm']:.0%} and 0.2 m {got['time_within_200mm']:.0%} of the"
              f" time, H {got['mean_H']:.3f} (compiled"
              f" {result[kind]['compiled_mean_H']:.3f}, flapping only {base['mean_H']:.3f}),"
              f" ends {got['ends']}")
    return result, tracks


def plot(tracks: dict, interval_s: float, out: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5))
    for row, (kind, (python, alone, points)) in zip(axes, tracks.items()):
        top, over_time = row
        for i, colour in zip(range(min(3, len(points))), ("C0", "C1", "C2")):
            target = course.target_at(points[i:i + 1], interval_s, python.time_s[None])[0]
            top.plot(target[:, 0], target[:, 1], "--", color=colour, lw=1)
            top.plot(python.com_m[i, :, 0], python.com_m[i, :, 1], color=colour, lw=1.5)
            d = distances(python, points, interval_s)[i]
            over_time.plot(python.time_s, d, color=colour, lw=1.2)
        d_alone = distances(alone, points, interval_s)
        flying = np.isfinite(d_alone).all(axis=0)  # while every flapping-only flight lasts
        over_time.plot(alone.time_s[flying], np.median(d_alone[:, flying], axis=0),
                       color="grey", lw=1, label="flapping only, median")
        top.set_ylim(-0.6, 0.6)
        top.set_xlabel("x, m")
        top.set_ylabel("y (left), m")
        top.set_title(f"{kind}: target (dashed) and butterfly, from above")
        over_time.set_xlabel("time, s")
        over_time.set_ylabel("distance to the target, m")
        over_time.set_ylim(0, 0.8)
        over_time.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="an optimize run folder, or a shipped network's name")
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--paths", type=int, default=20)
    parser.add_argument("--json", type=pathlib.Path)
    parser.add_argument("--figure", type=pathlib.Path)
    args = parser.parse_args()
    run_dir = networks.resolve(args.run)
    result, tracks = fly(run_dir, args.seed, args.paths)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    if args.figure:
        run_config = config.load(run_dir / runs.CONFIG)
        plot(tracks, run_config.task.follow_interval_s, args.figure)


if __name__ == "__main__":
    main()
