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
import math
import os
import pathlib
import time
from typing import Callable

import mujoco
import numpy as np

import papilio
from papilio import engine_log, files, parameters
from papilio.config import schema as config
from papilio.control import controllers, networks, optimizers
from papilio.experiments import evaluation, executors
from papilio.flight import analysis, trajectory
from papilio.outputs import plots
from papilio.runs import folders as runs
from papilio.tasks import fitness


class OptimizationError(ValueError):
    """A run folder that cannot be started or resumed; the message says why."""


WEIGHTS_BYTES = (1 << 20) + 40 * controllers.MAX_WEIGHTS
"""Largest best_weights.json or start_weights.json, bytes: 40 a weight, 1 MiB of room."""
NUMBER_BYTES = 40
"""Room for one number of a checkpoint or a log line, bytes (JSON writes at most 24)."""


def _line_bytes(run_config: config.RunConfig) -> int:
    """The longest a line of this run's log may be, bytes: each particle's position and
    velocity, the best position, and a few numbers per particle, with 64 KiB of room."""
    n, dim = run_config.search.particles, run_config.controller.nweight
    return (64 << 10) + NUMBER_BYTES * (2 * n * dim + 2 * dim + 8 * n)


def _checkpoint_bytes(run_config: config.RunConfig, config_toml: str) -> int:
    """The largest this run's checkpoint may be, bytes: its config text, the swarm's
    four arrays (PSO) or CMA-ES's pickled dim x dim matrices, with 1 MiB of room."""
    n, dim = run_config.search.particles, run_config.controller.nweight
    numbers = (4 * n + 2) * dim + 2 * n
    if run_config.optimize.optimizer == "cmaes":
        numbers += dim * dim
    return (1 << 20) + 3 * len(config_toml.encode()) + NUMBER_BYTES * numbers


def _read_log(path: pathlib.Path, generations: int, run_config: config.RunConfig
              ) -> list[dict]:
    """The first `generations` complete records of the log, rewriting it to them."""
    records: list[dict] = []
    line_bytes = _line_bytes(run_config)
    particles = run_config.search.particles
    if path.exists():
        with files.open_regular(path, "the log", OptimizationError) as log:
            while len(records) < generations:
                line = log.readline(line_bytes + 1)
                if not line:
                    break
                if len(line) > line_bytes:
                    raise OptimizationError(
                        f"{path}: line {len(records) + 1} is longer than {line_bytes:,} bytes,"
                        " more than a generation of this run writes: the run folder is damaged")
                try:
                    record = files.parse_json(line, "a line", OptimizationError)
                except OptimizationError:
                    break  # a line cut short by an interruption: flown again
                problem = _record_problem(record, len(records), particles)
                if problem:
                    raise OptimizationError(f"{path}: line {len(records) + 1} {problem}: the"
                                            " run folder is damaged")
                records.append(record)
    if len(records) != generations:
        raise OptimizationError(f"{path} holds {len(records)} complete generations but the"
                                f" checkpoint has {generations}: the run folder is damaged")
    runs.write_text(path, "".join(json.dumps(r) + "\n" for r in records))
    return records


def _record_problem(record, generation: int, particles: int) -> str:
    """What is wrong with a log record, as a message says it; '' if nothing."""
    if not isinstance(record, dict):
        return "is not a record of a generation"
    if record.get("generation") != generation or isinstance(record.get("generation"), bool):
        return f"is not generation {generation}"
    fitness_values = record.get("fitness")
    if not (isinstance(fitness_values, list) and len(fitness_values) == particles
            and all(_is_fitness(f) for f in fitness_values)
            and _is_fitness(record.get("best_fitness"))):
        return (f"does not hold {particles} fitness values and a best fitness (numbers, -inf"
                " for a failure)")
    return ""


def _is_fitness(value) -> bool:
    """A fitness as the log holds it: a finite number, or -inf for a failure."""
    return parameters.finite(value) or value == -math.inf


def _never_checkpointed(out: pathlib.Path) -> bool:
    """True for a run folder that a stop left before its first generation ended:
    only its config (and start weights) and an empty log, which a new start may
    replace."""
    names = {p.name for p in out.iterdir()} if out.is_dir() else set()
    return (names <= {runs.CONFIG, runs.LOG, runs.START_WEIGHTS, engine_log.LOG}
            and runs.CONFIG in names
            and (not (out / runs.LOG).exists() or (out / runs.LOG).stat().st_size == 0))


def _load_checkpoint(out: pathlib.Path, run_config: config.RunConfig, config_toml: str
                     ) -> tuple[dict, optimizers.Optimizer]:
    """The checkpoint of run folder out and the optimiser it holds, checked against the
    run's config: raises OptimizationError naming the first thing that is wrong."""
    path = out / runs.CHECKPOINT
    if not path.exists():
        raise OptimizationError(f"{out} has no {runs.CHECKPOINT}: it is not an optimize run folder"
                                " (or it was stopped before its first generation; start it"
                                " again without --resume)")

    def corrupt(why: str) -> OptimizationError:
        return OptimizationError(f"{path} is corrupt: {why}; it cannot be resumed")

    try:
        checkpoint = files.read_json(path, _checkpoint_bytes(run_config, config_toml),
                                     "the checkpoint", OptimizationError)
    except OptimizationError as error:
        raise corrupt(str(error)) from None
    if not isinstance(checkpoint, dict) or not {"generation", "optimizer"} <= set(checkpoint):
        raise corrupt("it is not a table with generation and optimizer")
    version = checkpoint.get("papilio_version")
    if version != papilio.__version__:
        shown = files.shown(version)[:40] if isinstance(version, str) else parameters.shown(
            version)
        raise OptimizationError(f"{out} was written by papilio {shown}, this is"
                                f" {papilio.__version__}: resume it with that version")
    if not _same_config(checkpoint.get("config_toml"), config_toml):
        raise OptimizationError(f"{out} was run with another configuration (its config.toml):"
                                " resume it without --config")
    wall = checkpoint.get("wall_s", 0.0)
    if not (parameters.finite(wall) and wall >= 0):
        raise corrupt(f"wall_s must be a number of seconds >= 0, got {parameters.shown(wall)}")
    try:
        optimizer = optimizers.restore(checkpoint["optimizer"], run_config.controller.nweight,
                                       run_config.search)
    except optimizers.OptimizerError as error:
        raise corrupt(str(error)) from None
    if optimizer.name != run_config.optimize.optimizer:
        raise corrupt(f"it holds the state of {optimizer.name}, the run's optimizer is"
                      f" {run_config.optimize.optimizer}")
    if checkpoint["generation"] != optimizer.generation:
        raise corrupt(f"its generation ({parameters.shown(checkpoint['generation'])}) is not"
                      f" its optimizer's ({optimizer.generation})")
    return checkpoint, optimizer


def _same_config(saved_toml, config_toml: str) -> bool:
    """Whether a checkpoint's config text means config_toml's configuration (its
    text may lack sections added since, whose defaults it then had)."""
    if saved_toml == config_toml:
        return True
    if not isinstance(saved_toml, str):
        return False
    try:
        return (config.from_dict(files.parse_toml(saved_toml, "", config.ConfigError))
                == config.from_dict(files.parse_toml(config_toml, "", config.ConfigError)))
    except config.ConfigError:
        return False


def optimize(run_config: config.RunConfig, out: pathlib.Path, resume: bool = False,
             executor=None, progress: Callable[[int, int, dict], None] | None = None,
             stop_after: int | None = None, start: np.ndarray | None = None) -> dict | None:
    """Run (or resume) experiment 2 into the run folder out.

    Args:
      run_config: the configuration ([optimize] and [search] included). On
        resume, that of the run folder.
      executor: an executor (executors.make; default: the local one, one Batch
        over this machine's cores).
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
    executor = executor or executors.LocalExecutor()
    config_toml = config.dumps(run_config)
    search, settings = run_config.search, run_config.optimize
    start = time.perf_counter()
    if resume and not (out / runs.CHECKPOINT).exists() and _never_checkpointed(out):
        resume = False  # stopped before its first generation: nothing to continue
        if start_weights is None and (out / runs.START_WEIGHTS).exists():  # but its start
            start_weights = _read_weights(out / runs.START_WEIGHTS,
                                          run_config.controller.nweight)[1]
    elif resume and start_weights is not None:
        raise OptimizationError("start weights begin a new run; --resume continues one from"
                                " its checkpoint")
    if resume:
        checkpoint, optimizer = _load_checkpoint(out, run_config, config_toml)
        history = _read_log(out / runs.LOG, optimizer.generation, run_config)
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
        # the optimiser is made (its settings checked) and the butterfly compiled by
        # MuJoCo (which may refuse its masses and lengths) before anything is written
        optimizer = optimizers.make(settings.optimizer, run_config.controller.nweight,
                                    search, settings.seed, start_weights)
        evaluation.flights_for(config_toml, 1)
        out.mkdir(parents=True, exist_ok=True)
        runs.write_text(out / runs.CONFIG, config_toml)
        if start_weights is not None:
            runs.write_text(out / runs.START_WEIGHTS, json.dumps(
                {"controller": config.to_dict(run_config)["controller"],
                 "weights": [float(w) for w in start_weights]}))
        runs.write_text(out / runs.LOG, "")
        history, wall_before = [], 0.0

    done_now = 0
    with engine_log.capture(out / engine_log.LOG):  # MuJoCo's warnings, if any
        while optimizer.generation < search.iterations:
            if stop_after is not None and done_now >= stop_after:
                return None
            weights = optimizer.ask()
            result = evaluation.evaluate(executor, config_toml, weights, settings.fitness)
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
    if isinstance(score, fitness.Follow):
        summary["best_follow"] = score.figures(record)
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
    summary["mujoco_warnings"] = engine_log.messages(out / engine_log.LOG)
    runs.write_json(out / runs.SUMMARY, summary)
    return summary


def _read_weights(path: pathlib.Path, nweight: int | None = None
                  ) -> tuple[dict, np.ndarray]:
    """The table of a weights file (best_weights.json, start_weights.json) and its
    weights: finite numbers of magnitude at most MAX_ABS_WEIGHT, nweight of them if
    given."""
    saved = files.read_json(path, WEIGHTS_BYTES, "the weights file", OptimizationError)
    if not isinstance(saved, dict) or "weights" not in saved:
        raise OptimizationError(f"{path} is corrupt: it has no weights")
    try:
        weights = np.asarray(saved["weights"], dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise OptimizationError(f"{path} is corrupt: its weights are not a list of"
                                " numbers") from None
    if weights.ndim != 1 or (nweight is not None and weights.shape != (nweight,)):
        raise OptimizationError(f"{path} holds {weights.size} weights in shape {weights.shape};"
                                f" the network needs {nweight if nweight else 'a list'}")
    if not np.all(np.isfinite(weights)):
        raise OptimizationError(f"{path} holds non-finite weights")
    if np.any(np.abs(weights) > MAX_ABS_WEIGHT):
        raise OptimizationError(f"{path} holds weights beyond +-{MAX_ABS_WEIGHT:g}: not a"
                                " network's weights")
    return saved, weights


MAX_ABS_WEIGHT = 1e9
"""The largest magnitude of a weight papilio reads (a trained network's are a few)."""


def load_weights(run_dir: pathlib.Path,
                 controller: controllers.ControllerParams | None = None) -> np.ndarray:
    """The best weights of an optimize run folder, (nweight,).

    They are checked for the size of the network that best_weights.json names
    (the paper's 4-4-1 where it names none, as the paper network's files and
    those written before the mlp existed do) and, given controller, that this
    network is controller (a config's [controller]).
    """
    path = pathlib.Path(run_dir) / runs.WEIGHTS
    if not files.exists(path):
        shipped = ", ".join(networks.names()) or "none"
        raise OptimizationError(f"{files.shown(path)} not found: --weights takes a finished"
                                " `papilio optimize` run folder or a network shipped with"
                                f" papilio ({shipped})")
    saved, weights = _read_weights(path)
    table = saved.get("controller", {})
    try:
        if not isinstance(table, dict):
            raise config.ConfigError("not a table")
        network = config.controller_from_dict(table)
    except config.ConfigError:
        raise OptimizationError(f"{path} is corrupt: its controller cannot be read") from None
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
