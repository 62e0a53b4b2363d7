"""Ooe et al.'s experiments as functions that leave a run folder.

Experiment 1 (``fly``): flapping only, feathering held at 0; the body's
centre-of-mass track over the flight.
"""

from __future__ import annotations

import pathlib
import platform
import time
from typing import Callable

import mujoco
import numpy as np

import papilio
from papilio import (analysis, config, controllers, fitness, flapping, model, plots, runs,
                     simulation, trajectory)

TRAJECTORY = "trajectory.npz"
SUMMARY = "summary.json"
CONFIG = "config.toml"
PLOTS = ("track.png", "flapping.png", "pitch.png")


def build(run_config: config.RunConfig) -> tuple[model.ButterflyModel, flapping.FlappingCurve]:
    """The compiled butterfly and its flapping curve for a validated config."""
    run_config.validate()
    butterfly = model.build(run_config.butterfly, run_config.aero, run_config.servo,
                            timestep_s=run_config.flight.dt_s)
    return butterfly, flapping.FlappingCurve.from_params(run_config.flapping)


def flights_of(run_config: config.RunConfig, butterfly: model.ButterflyModel,
               curve: flapping.FlappingCurve, nthread: int = 1) -> simulation.Flights:
    """The Flights of a config's butterfly and curve, with its task's course."""
    course = run_config.task.course if run_config.task.flies_course else None
    return simulation.Flights(butterfly, curve, run_config.flight, nthread=nthread,
                              course=course)


def fitness_of(run_config: config.RunConfig, name: str | None = None
               ) -> fitness.Eq5 | fitness.Cruise | fitness.Waypoints:
    """The fitness name (default optimize.fitness) of a config's flights."""
    course = run_config.task.course if run_config.task.flies_course else None
    return fitness.make(name or run_config.optimize.fitness, run_config.flight,
                        run_config.cruise, run_config.butterfly.total_mass_kg, course=course)


def fly(run_config: config.RunConfig, out: pathlib.Path, nthread: int = 1,
        overwrite: bool = False, progress: Callable[[int, int], None] | None = None,
        weights: np.ndarray | None = None) -> dict:
    """One flight; writes the run folder out.

    Without weights, experiment 1: flapping only, feathering 0. With weights
    (those of the config's [controller] network, as `papilio optimize` found
    them), the network sets the feathering (and, for an mlp, modulates the
    flapping). The summary also gives the flight's fitness H, and under the
    cruise fitness its terms ("cruise").
    Writes config.toml (re-runnable), trajectory.npz, summary.json and the
    plots track.png, flapping.png and pitch.png. Returns the summary.
    """
    out = pathlib.Path(out)
    with runs.locked(out):
        runs.check_destination(out, overwrite)
        butterfly, curve = build(run_config)
        params = run_config.flight
        trajectory.check_disk(out.parent, params, butterfly.model.nq, butterfly.model.nv)
        flights = flights_of(run_config, butterfly, curve, nthread=nthread)
        controller = None
        if weights is not None:
            controller = controllers.make(run_config.controller, weights,
                                          butterfly.butterfly.feather_range_rad)
        score = fitness_of(run_config)
        with runs.staged(out, overwrite) as stage:
            writer = trajectory.Writer(stage / TRAJECTORY, params.nsample)
            stats = analysis.SampleStats()
            start = time.perf_counter()
            record = flights.run(1, controller, progress=progress, score=score,
                                 sink=simulation.Tee(writer, stats), power=score.needs_power)
            wall = time.perf_counter() - start
            plotted = writer.close(record)
            summary = {
                "experiment": "flapping_only" if weights is None else (
                    "feathering_network" if run_config.controller.kind == "paper"
                    else "mlp_controller"),
                "preset": run_config.preset,
                **analysis.flight_summary(record, stats=stats),
                "H": float(score.flight_fitness(record)[0]),
                "fitness_variant": run_config.optimize.fitness,
                "wall_s": wall,
                "dt_s": params.dt_s,
                "papilio_version": papilio.__version__,
                "mujoco_version": mujoco.__version__,
                "machine": f"{platform.machine()} {platform.processor() or platform.system()}",
                "threads": nthread,
            }
            if isinstance(score, fitness.Cruise):
                summary["cruise"] = score.figures(record)
            if isinstance(score, fitness.Waypoints):
                summary["course"] = score.figures(record)
            if run_config.task.name != "none":
                summary["task"] = run_config.task.name
            lift_time, lift = analysis.held_body_lift(butterfly, curve)
            summary["held_body_mean_lift_n"] = float(lift.mean())
            summary["weight_n"] = analysis.weight_n(butterfly)
            (stage / CONFIG).write_text(config.dumps(run_config))
            runs.write_json(stage / SUMMARY, summary)
            plots.track(plotted, stage / PLOTS[0], altitude_limit_m=params.altitude_limit_m)
            plots.flapping_period(plotted, curve.period_s, stage / PLOTS[1],
                                  lift=(lift_time, lift), weight_n=summary["weight_n"])
            plots.pitch(plotted, stage / PLOTS[2])
    return summary
