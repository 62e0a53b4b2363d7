"""Experiment 2: the feathering network's weights found by PSO (or CMA-ES).

The same machinery optimises any controller of the config's [controller]
section (the paper's 4-4-1 network, or an mlp that also modulates the
flapping) for any fitness of [optimize] (eq. 5, or cruise).

Each generation flies every particle's weights once (an executor: one Batch
here, or chunks on a Ray cluster), tells the optimiser their fitness H,
appends the generation to ``generations.jsonl`` and then replaces
``checkpoint.json`` atomically. ``--resume`` continues from the checkpoint and
ends with exactly the result of an uninterrupted run: generations that were
logged after the last checkpoint are dropped and flown again, and flights
depend only on their weights.
"""

from __future__ import annotations

import json
import os
import pathlib
import time
import tomllib
from typing import Callable

import mujoco
import numpy as np

import papilio
from papilio.config import schema as config
from papilio.control import controllers, networks, optimizers
from papilio.experiments import evaluation
from papilio.flight import analysis, trajectory
from papilio.outputs import plots
from papilio.runs import folders as runs
from papilio.tasks import fitness


class OptimizationError(ValueError):
    """A run folder that cannot be started or resumed; the message says why."""


def _read_log(path: pathlib.Path, generations: int) -> list[dict]:
    """The first `generations` complete records of the log, rewriting it to them."""
    records = []
    if path.exists():
        for line in path.read_text().splitlines():
            if len(records) == generations:
                break
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                break  # a line cut short by an interruption: flown again
    if len(records) != generations:
        raise OptimizationError(f"{path} holds {len(records)} complete generations but the"
                                f" checkpoint has {generations}: the run folder is damaged")
    runs.write_text(path, "".join(json.dumps(r) + "\n" for r in records))
    return records


def _never_checkpointed(out: pathlib.Path) -> bool:
    """True for a run folder that a stop left before its first generation ended:
    only its config (and start weights) and an empty log, which a new start may
    replace."""
    names = {p.name for p in out.iterdir()} if out.is_dir() else set()
    return (names <= {runs.CONFIG, runs.LOG, runs.START_WEIGHTS} and runs.CONFIG in names
            and (not (out / runs.LOG).exists() or (out / runs.LOG).stat().st_size == 0))


def _load_checkpoint(out: pathlib.Path, config_toml: str) -> dict:
    path = out / runs.CHECKPOINT
    if not path.exists():
        raise OptimizationError(f"{out} has no {runs.CHECKPOINT}: it is not an optimize run folder"
                                " (or it was stopped before its first generation; start it"
                                " again without --resume)")
    try:
        checkpoint = json.loads(path.read_text())
        checkpoint["generation"], checkpoint["optimizer"]
    except (json.JSONDecodeError, KeyError, TypeError):
        raise OptimizationError(f"{path} is corrupt: it cannot be resumed") from None
    if checkpoint.get("papilio_version") != papilio.__version__:
        raise OptimizationError(
            f"{out} was written by papilio {checkpoint.get('papilio_version')}, this is"
            f" {papilio.__version__}: resume it with that version")
    if not _same_config(checkpoint.get("config_toml"), config_toml):
        raise OptimizationError(f"{out} was run with another configuration (its config.toml):"
                                " resume it without --config")
    return checkpoint


def _same_config(saved_toml, config_toml: str) -> bool:
    """Whether a checkpoint's config text means config_toml's configuration (its
    text may lack sections added since, whose defaults it then had)."""
    if saved_toml == config_toml:
        return True
    try:
        return (config.from_dict(tomllib.loads(saved_toml))
                == config.from_dict(tomllib.loads(config_toml)))
    except (TypeError, tomllib.TOMLDecodeError, config.ConfigError):
        return False


def optimize(run_config: config.RunConfig, out: pathlib.Path, resume: bool = False,
             executor=None, progress: Callable[[int, int, dict], None] | None = None,
             stop_after: int | None = None, start: np.ndarray | None = None) -> dict | None:
    """Run (or resume) experiment 2 into the run folder out.

    Args:
      run_config: the configuration ([optimize] and [search] included). On
        resume, that of the run folder.
      executor: a LocalExecutor (default) or RayExecutor.
      progress: called as progress(generation, generations, record) after each.
      stop_after: stop (as an interruption would) after this many generations
        in this call; None runs to the end.
      start: weights to centre the first generation on (a new run only; kept
        in the run folder as start_weights.json), e.g. another run's best.

    Returns:
      The summary, or None when stopped early by stop_after.
    """
    out = pathlib.Path(out)
    with runs.locked(out):
        return _optimize(run_config, out, resume, executor, progress, stop_after, start)


def _optimize(run_config: config.RunConfig, out: pathlib.Path, resume: bool, executor,
              progress: Callable[[int, int, dict], None] | None, stop_after: int | None,
              start_weights: np.ndarray | None) -> dict | None:
    executor = executor or evaluation.LocalExecutor()
    config_toml = config.dumps(run_config)
    search, settings = run_config.search, run_config.optimize
    start = time.perf_counter()
    if resume and not (out / runs.CHECKPOINT).exists() and _never_checkpointed(out):
        resume = False  # stopped before its first generation: nothing to continue
        if start_weights is None and (out / runs.START_WEIGHTS).exists():  # but its start
            try:
                start_weights = np.asarray(
                    json.loads((out / runs.START_WEIGHTS).read_text())["weights"], dtype=float)
            except (json.JSONDecodeError, KeyError, TypeError, ValueError):
                raise OptimizationError(f"{out / runs.START_WEIGHTS} is corrupt") from None
    elif resume and start_weights is not None:
        raise OptimizationError("start weights begin a new run; --resume continues one from"
                                " its checkpoint")
    if resume:
        checkpoint = _load_checkpoint(out, config_toml)
        try:
            optimizer = optimizers.restore(checkpoint["optimizer"])
        except (KeyError, TypeError, ValueError, AttributeError):
            raise OptimizationError(f"{out / runs.CHECKPOINT} is corrupt: its optimizer state"
                                    " cannot be restored") from None
        history = _read_log(out / runs.LOG, optimizer.generation)
        wall_before = float(checkpoint.get("wall_s", 0.0))
    else:
        if out.exists() and not out.is_dir():
            raise OptimizationError(f"output path {out} exists and is not a folder")
        if out.exists() and any(out.iterdir()) and not _never_checkpointed(out):
            raise OptimizationError(f"output folder {out} already exists: choose another --out,"
                                    " or continue it with --resume")
        run_config.validate()
        if (start_weights is not None
                and np.shape(start_weights) != (run_config.controller.nweight,)):
            raise OptimizationError(
                f"the start weights are {np.size(start_weights)} numbers; the"
                f" {run_config.controller.describe()} network needs"
                f" {run_config.controller.nweight}")
        out.mkdir(parents=True, exist_ok=True)
        (out / runs.CONFIG).write_text(config_toml)
        optimizer = optimizers.make(settings.optimizer, run_config.controller.nweight,
                                    search, settings.seed, start_weights)
        if start_weights is not None:
            runs.write_text(out / runs.START_WEIGHTS, json.dumps(
                {"controller": config.to_dict(run_config)["controller"],
                 "weights": [float(w) for w in start_weights]}))
        (out / runs.LOG).write_text("")
        history, wall_before = [], 0.0

    done_now = 0
    while optimizer.generation < search.iterations:
        if stop_after is not None and done_now >= stop_after:
            return None
        weights = optimizer.ask()
        result = executor.evaluate(config_toml, weights, settings.fitness)
        record = optimizer.tell(result.fitness)
        record["steps"] = result.steps.tolist()
        record["final_x_m"] = result.final_x_m.tolist()
        record["terminated"] = result.terminated
        with open(out / runs.LOG, "a") as log:
            log.write(json.dumps(record) + "\n")
            log.flush()
            os.fsync(log.fileno())
        history.append(record)
        runs.write_text(out / runs.CHECKPOINT, json.dumps({
            "papilio_version": papilio.__version__, "config_toml": config_toml,
            "generation": optimizer.generation, "optimizer": optimizer.state(),
            "wall_s": wall_before + time.perf_counter() - start}))
        done_now += 1
        if progress:
            progress(optimizer.generation, search.iterations, record)

    wall = wall_before + time.perf_counter() - start
    return _finish(run_config, config_toml, out, optimizer, history, wall)


def _finish(run_config: config.RunConfig, config_toml: str, out: pathlib.Path,
            optimizer, history: list[dict], wall_s: float) -> dict:
    """Fly the best weights once more with full records; write weights, summary, plots."""
    best = np.asarray(optimizer.best_position)
    record, h = evaluation.fly_weights(config_toml, best[None, :], run_config.optimize.fitness,
                                       nthread=1)
    flapping_only = evaluation.flights_for(config_toml, 1).run(1)
    flight = analysis.flight_summary(record)
    best_per_generation = [max(r["fitness"]) for r in history]
    paper = run_config.controller.kind == "paper"
    summary = {
        "experiment": "feathering_network" if paper else "mlp_controller",
        "optimizer": run_config.optimize.optimizer,
        "fitness_variant": run_config.optimize.fitness,
        "seed": run_config.optimize.seed,
        "particles": run_config.search.particles,
        "generations": len(history),
        "initial_best_H": best_per_generation[0],
        "final_best_H": optimizer.best_fitness,
        "replayed_best_H": float(h[0]),
        "best_forward_speed_mps": flight["mean_forward_speed_mps"],
        "best_final_x_m": flight["final_x_m"],
        "best_final_z_m": flight["final_z_m"],
        "best_sim_time_s": flight["sim_time_s"],
        "best_terminated": flight["terminated"],
        "wall_s": wall_s,
        "papilio_version": papilio.__version__,
        "mujoco_version": mujoco.__version__,
    }
    score = evaluation.fitness_for(config_toml, run_config.optimize.fitness)
    if isinstance(score, fitness.Cruise):
        summary["best_cruise"] = score.figures(record)
    if isinstance(score, fitness.Waypoints):
        summary["best_course"] = score.figures(record)
    weights = {
        "layout": "4-4-1 network: [0:16] hidden weights (unit i, input j at 4 i + j),"
                  " [16:20] hidden biases, [20:24] output weights, [24] output bias;"
                  " inputs pitch/(pi/2), altitude/0.5 m, flap/(pi/2), flap state",
        "papilio_version": papilio.__version__,
        "weights": best.tolist(),
        "H": optimizer.best_fitness,
    }
    if not paper:
        weights["layout"] = (f"{run_config.controller.describe()}: layer by layer from the"
                             " inputs, each layer's weights row-major (unit i, input j at"
                             " offset + n_in i + j) and then its biases")
        weights["controller"] = config.to_dict(run_config)["controller"]
    runs.write_npz(out / runs.TRAJECTORY, trajectory.arrays(record))
    runs.write_json(out / runs.WEIGHTS, weights)
    plots.fitness_history(history, out / runs.OPTIMIZE_PLOTS[0])
    plots.feathering(record, out / runs.OPTIMIZE_PLOTS[1])
    plots.track(record, out / runs.OPTIMIZE_PLOTS[2], altitude_limit_m=run_config.flight.altitude_limit_m,
                label="optimised", overlay=(flapping_only, "flapping only"))
    plots.pitch(record, out / runs.OPTIMIZE_PLOTS[3])
    runs.write_json(out / runs.SUMMARY, summary)
    return summary


def load_weights(run_dir: pathlib.Path,
                 controller: controllers.ControllerParams | None = None) -> np.ndarray:
    """The best weights of an optimize run folder, (nweight,).

    They are checked for the size of the network that best_weights.json names
    (the paper's 4-4-1 where it names none, as the paper network's files and
    those written before the mlp existed do) and, given controller, that this
    network is controller (a config's [controller]).
    """
    path = pathlib.Path(run_dir) / runs.WEIGHTS
    try:
        saved = json.loads(path.read_text())
        weights = np.asarray(saved["weights"], dtype=float)
    except OSError:
        shipped = ", ".join(networks.names()) or "none"
        raise OptimizationError(f"{path} not found: --weights takes a finished"
                                " `papilio optimize` run folder or a network shipped with"
                                f" papilio ({shipped})") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError):
        raise OptimizationError(f"{path} is corrupt") from None
    try:
        network = config.controller_from_dict(saved.get("controller", {}))
    except config.ConfigError:
        raise OptimizationError(f"{path} is corrupt: its controller cannot be read") from None
    if weights.shape == (network.nweight,) and not np.all(np.isfinite(weights)):
        raise OptimizationError(f"{path} holds non-finite weights")
    if weights.shape != (network.nweight,):
        raise OptimizationError(
            f"{path} holds {weights.size} weights; the {network.describe()} network needs"
            f" {network.nweight}")
    if controller is not None and controller != network:
        raise OptimizationError(
            f"{path} holds the weights of the {network.describe()} network, but the"
            f" config's [controller] is the {controller.describe()} one: fly them with the"
            " run folder's config.toml, or a config with the same [controller] section")
    return weights
