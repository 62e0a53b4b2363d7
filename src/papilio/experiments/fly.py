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
from papilio import engine_log
from papilio.config import schema as config
from papilio.config import factory
from papilio.flight import analysis, trajectory
from papilio.flight.record import Tee
from papilio.outputs import plots
from papilio.runs import folders as runs
from papilio.tasks import fitness

def fly(run_config: config.RunConfig, out: pathlib.Path, nthread: int = 1,
        overwrite: bool = False, progress: Callable[[int, int], None] | None = None,
        weights: np.ndarray | None = None) -> dict:
    """One flight; writes the run folder out.

    Without weights, experiment 1: flapping only, feathering 0. With weights
    (those of the config's [controller] network, as `papilio optimize` found
    them), the network sets the feathering (and, for an mlp, modulates the
    flapping). The summary also gives the flight's fitness H, and under the
    cruise fitness its terms ("cruise"), and its power budget over whole wingbeats
    after flight.steady_after_s ("power", papilio.flight.budget; None without one).
    Writes config.toml (re-runnable), trajectory.npz, summary.json and the
    plots track.png, flapping.png and pitch.png, and where MuJoCo warned, its
    messages in mujoco.log (the summary's mujoco_warnings quotes them). Returns the
    summary.
    """
    out = pathlib.Path(out)
    with runs.locked(out):
        runs.check_destination(out, overwrite)
        butterfly, curve = factory.build(run_config)
        params = run_config.flight
        trajectory.check_disk(out.parent, params, butterfly.model.nq, butterfly.model.nv)
        flights = factory.flights_of(run_config, butterfly, curve, nthread=nthread)
        controller = None
        if weights is not None:
            controller = factory.controller_of(run_config, weights)
        score = factory.fitness_of(run_config)
        with runs.staged(out, overwrite) as stage:
            writer = trajectory.Writer(stage / runs.TRAJECTORY, params.nsample)
            stats = analysis.SampleStats()
            start = time.perf_counter()
            with engine_log.capture(stage / engine_log.LOG):  # MuJoCo's warnings, if any
                record = flights.run(1, controller, progress=progress, score=score,
                                     sink=Tee(writer, stats), power=score.needs_power,
                                     budget=True)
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
                "mujoco_warnings": engine_log.messages(stage / engine_log.LOG),
            }
            summary["power"] = record.power_budget.figures(
                0, run_config.butterfly.total_mass_kg)
            if isinstance(score, fitness.Cruise):
                summary["cruise"] = score.figures(record)
            if isinstance(score, fitness.Waypoints):
                summary["course"] = score.figures(record)
            if isinstance(score, fitness.Follow):
                summary["follow"] = score.figures(record)
            if run_config.task.name != "none":
                summary["task"] = run_config.task.name
            lift_time, lift = analysis.held_body_lift(butterfly, curve)
            summary["held_body_mean_lift_n"] = float(lift.mean())
            summary["weight_n"] = analysis.weight_n(butterfly)
            runs.write_text(stage / runs.CONFIG, config.dumps(run_config))
            runs.write_json(stage / runs.SUMMARY, summary)
            plots.track(plotted, stage / runs.FLY_PLOTS[0], altitude_limit_m=params.altitude_limit_m)
            plots.flapping_period(plotted, curve.period_s, stage / runs.FLY_PLOTS[1],
                                  lift=(lift_time, lift), weight_n=summary["weight_n"])
            plots.pitch(plotted, stage / runs.FLY_PLOTS[2])
    return summary
