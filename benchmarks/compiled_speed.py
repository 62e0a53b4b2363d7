"""Speed of the compiled path, side by side with the Python path and bare MuJoCo.

In one process, alternating (best of --repeat each):

  one 10 s flight of the paper model on one thread, with the altitude band
  off so that every flight runs every step:
    bare timed   mujoco.rollout of the same model without papilio.aero, its
                 servo commands computed beforehand, with the wall-clock timer
                 that the mujoco package installs (as a user's rollout runs);
    bare         the same without that timer (papilio.physics.engine_timer): the
                 engine alone, as papilio's own batches step;
    bare + aero  the same with papilio.aero (the engine and papilio's air);
    python       papilio's Python path (Flights) with the paper's
                 4-4-1 network called every 1 ms;
    compiled     papilio.drive (drive.CompiledFlights) with the same network;
    fast         compiled, in the preset's fast mode (papilio.config.fast);
  a worst-case generation: 20 such flights on all cores, python, compiled
  and fast;
  each step's cost against the untimed bare step, at the paper's dt and
  in fast mode, with and without its corrections: bare + aero and the
  compiled butterfly (papilio model --weights) against bare, in blocks of 2 400 steps interleaved round by round,
  whose median ratio a noisy host moves less than it moves whole flights;
  a CMA-ES generation of 256 networks in fast mode, with the band on (as
  in an optimisation).

Run:

    .venv/bin/python benchmarks/compiled_speed.py [--repeat 3] [--json FILE] [--steps-only]
"""

import argparse
import contextlib
import dataclasses
import json
import os
import time

import mujoco
import numpy as np
from mujoco import rollout

from papilio.compiled import drive
from papilio.config import schema as config, fast
from papilio.config import factory
from papilio.control import controllers
from papilio.experiments import evaluation
from papilio.flight.flights import Flights
from papilio.flight.record import DISCARD
from papilio.physics import engine_timer, flapping, model

try:
    from flight_speed import cpu_name
except ImportError:  # run from elsewhere
    import platform

    def cpu_name() -> str:
        return platform.processor() or platform.machine()


def cpu_ticks() -> tuple[int, int] | None:
    """(steal, all) CPU ticks since boot from /proc/stat (Linux), None elsewhere:
    on a virtual machine, steal is the time the host ran something else while
    this machine's CPUs wanted to run."""
    try:
        with open("/proc/stat") as file:
            fields = [int(v) for v in file.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


def steal_share(before: tuple[int, int] | None) -> float | None:
    """The share of CPU time stolen by the host since before (cpu_ticks())."""
    after = cpu_ticks()
    if before is None or after is None or after[1] == before[1]:
        return None
    return (after[0] - before[0]) / (after[1] - before[1])


def worst_case(run_config: config.RunConfig) -> config.RunConfig:
    """run_config with the altitude band off: every flight runs its whole time."""
    return dataclasses.replace(run_config, flight=dataclasses.replace(
        run_config.flight, altitude_limit_m=1e9))


def bare(run_config: config.RunConfig, with_aero: bool, timed: bool = False) -> float:
    """Wall time of mujoco.rollout of the flapping-only flight, s; timed: with
    the mujoco package's timer."""
    butterfly = model.build(run_config.butterfly, run_config.aero, run_config.servo,
                            timestep_s=run_config.flight.dt_s, with_plugin=with_aero)
    curve = flapping.FlappingCurve.from_params(run_config.flapping)
    flights = Flights(butterfly, curve, run_config.flight, nthread=1)
    state, control = flights.rollout_inputs()
    m, data = butterfly.model, mujoco.MjData(butterfly.model)
    nstep = run_config.flight.nstep
    with contextlib.nullcontext() if timed else engine_timer.off():
        start = time.perf_counter()
        rollout.rollout(m, data, state[None], control, nstep=nstep)
        return time.perf_counter() - start


BLOCK_STEPS = 2400
"""Steps of each block of step_ratios (0.2 s at the paper's dt, 0.8 s in fast mode)."""


def step_models(run_config: config.RunConfig, weights: np.ndarray
                ) -> dict[str, tuple[mujoco.MjModel, np.ndarray, np.ndarray | None]]:
    """The three models that step_ratios times, each with its start state and its
    servo commands (None: its own drive sets them): bare (no papilio.aero, commands
    precomputed), bare + aero, and the compiled butterfly (papilio.drive with
    weights, papilio model --weights)."""
    butterfly, curve = factory.build(run_config)
    vacuum = model.build(run_config.butterfly, run_config.aero, run_config.servo,
                         timestep_s=run_config.flight.dt_s, with_plugin=False)
    runs = {}
    for name, butterfly_ in (("bare", vacuum), ("bare_aero", butterfly)):
        flights = Flights(butterfly_, curve, run_config.flight, nthread=1)
        state, control = flights.rollout_inputs()
        runs[name] = (butterfly_.model, state, control)
    standalone = drive.standalone(butterfly, curve, run_config, weights).model
    data = mujoco.MjData(standalone)
    mujoco.mj_resetDataKeyframe(standalone, data, standalone.key("start").id)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(standalone, full))
    mujoco.mj_getState(standalone, data, state, full)
    runs["compiled"] = (standalone, state, None)
    return runs


def step_ratios(run_config: config.RunConfig, weights: np.ndarray,
                block_steps: int = BLOCK_STEPS, rounds: int = 60
                ) -> dict[str, dict[str, float]]:
    """Each step's cost against MuJoCo's untimed bare step, from short interleaved blocks.

    Each round runs block_steps steps through mujoco.rollout from the same start for
    each of the three models of step_models in turn. A noisy host slows the three
    alike within a round, so the median of the rounds' ratios holds where the best of
    whole flights drifts. The blocks have the same number of steps at any dt, so that
    each rollout call's fixed cost weighs the same.

    Returns, per model: the median ratio to bare and its quartiles, and the fastest
    block's time per step, us.
    """
    runs = {name: (m, state, None if control is None else control[:, :block_steps])
            for name, (m, state, control) in step_models(run_config, weights).items()}
    walls = {name: [] for name in runs}
    with engine_timer.off():
        for _ in range(rounds):
            for name, (m, state, control) in runs.items():
                data = mujoco.MjData(m)
                start = time.perf_counter()
                rollout.rollout(m, data, state[None], control, nstep=block_steps)
                walls[name].append((time.perf_counter() - start) / block_steps)
    bare_ = np.array(walls["bare"])
    out = {}
    for name, values in walls.items():
        ratio = np.array(values) / bare_
        out[name] = {"median_ratio": float(np.median(ratio)),
                     "quartiles": [float(np.percentile(ratio, 25)),
                                   float(np.percentile(ratio, 75))],
                     "fastest_us_per_step": float(min(values) * 1e6)}
    return out


def print_ratios(ratios: dict[str, dict[str, dict[str, float]]]) -> None:
    for mode, table in ratios.items():
        print(f"each step against the untimed bare step, {mode} dt (median of interleaved"
              f" blocks of {BLOCK_STEPS} steps, quartiles):")
        for name, row in table.items():
            low, high = row["quartiles"]
            print(f"  {name:10s} {row['median_ratio']:5.3f}x ({low:5.3f}-{high:5.3f})"
                  f"  fastest block {row['fastest_us_per_step']:5.2f} us/step")


def python_path(run_config: config.RunConfig, weights: np.ndarray, nthread: int) -> float:
    butterfly, curve = factory.build(run_config)
    flights = Flights(butterfly, curve, run_config.flight, nthread=nthread)
    network = controllers.make(run_config.controller, weights,
                               butterfly.butterfly.feather_range_rad)
    start = time.perf_counter()
    flights.run(len(weights), network, sink=DISCARD)
    return time.perf_counter() - start


def compiled_path(run_config: config.RunConfig, weights: np.ndarray, nthread: int) -> float:
    butterfly, curve = factory.build(run_config)
    flights = Flights(butterfly, curve, run_config.flight, nthread=nthread)
    compiled = drive.CompiledFlights(flights, run_config.controller, nthread=nthread)
    start = time.perf_counter()
    compiled.run(weights)
    return time.perf_counter() - start


def cmaes_generation(run_config: config.RunConfig, particles: int) -> tuple[float, int]:
    """Wall time and physics steps of one generation of CMA-ES's first draw."""
    from papilio.control import optimizers

    optimizer = optimizers.make("cmaes", run_config.controller.nweight, dataclasses.replace(
        run_config.search, particles=particles), seed=0)
    toml = config.dumps(run_config)
    executor = evaluation.LocalExecutor(nthread=0)
    weights = optimizer.ask()
    evaluation.compiled_for(toml, run_config.optimize.fitness, 0)  # built outside the timing
    start = time.perf_counter()
    result = executor.evaluate(toml, weights, run_config.optimize.fitness)
    return time.perf_counter() - start, int(result.steps.sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json")
    parser.add_argument("--steps-only", action="store_true",
                        help="only each step's cost against the bare step (seconds, not minutes)")
    args = parser.parse_args()
    paper = worst_case(config.from_dict({}))
    quick = worst_case(fast.apply(config.from_dict({})))
    # the fast mode's step without its two corrections: what they cost per step
    plain = dataclasses.replace(quick, aero=fast.corrected(quick.aero, on=False))
    rng = np.random.default_rng(0)
    one, twenty = rng.uniform(-1, 1, (1, 25)), rng.uniform(-1, 1, (20, 25))
    if args.steps_only:
        ticks = cpu_ticks()
        ratios = {"paper": step_ratios(paper, one[0]), "fast": step_ratios(quick, one[0]),
                  "fast, uncorrected": step_ratios(plain, one[0])}
        print_ratios(ratios)
        print(f"CPU time stolen by the host: {steal_share(ticks) or 0:.0%}")
        if args.json:
            with open(args.json, "w") as file:
                json.dump({"date": time.strftime("%Y-%m-%d"), "step_ratio": ratios}, file,
                          indent=2)
        return
    single = {"bare_timed": lambda: bare(paper, False, timed=True),
              "bare": lambda: bare(paper, False), "bare_aero": lambda: bare(paper, True),
              "python": lambda: python_path(paper, one, 1),
              "compiled": lambda: compiled_path(paper, one, 1),
              "fast": lambda: compiled_path(quick, one, 1)}
    generation = {"python": lambda: python_path(paper, twenty, 0),
                  "compiled": lambda: compiled_path(paper, twenty, 0),
                  "fast": lambda: compiled_path(quick, twenty, 0)}
    ticks = cpu_ticks()
    walls = {f"flight_{name}": [] for name in single}
    walls.update({f"generation_{name}": [] for name in generation})
    for _ in range(args.repeat):  # alternating, so that all see the same machine
        for name, run in single.items():
            walls[f"flight_{name}"].append(run())
        for name, run in generation.items():
            walls[f"generation_{name}"].append(run())
    best = {name: min(values) for name, values in walls.items()}
    ratios = {"paper": step_ratios(paper, one[0]), "fast": step_ratios(quick, one[0]),
              "fast, uncorrected": step_ratios(plain, one[0])}
    steal = steal_share(ticks)
    cma_config = fast.apply(config.from_dict({"optimize": {"optimizer": "cmaes"}}))
    cma_wall, cma_steps = cmaes_generation(cma_config, 256)
    steps = paper.flight.nstep
    figures = {"date": time.strftime("%Y-%m-%d"), "machine": f"{cpu_name()},"
               f" {os.cpu_count()} CPUs", "mujoco": mujoco.__version__,
               "repeat": args.repeat, "paper_steps": steps, "cpu_steal_share": steal,
               "fast_dt_s": quick.flight.dt_s, "best_wall_s": best, "all_wall_s": walls,
               "step_ratio": ratios,
               "cmaes256_generation_wall_s": cma_wall, "cmaes256_generation_steps": cma_steps}
    print(f"10 s flight, paper model, paper network, one thread (best of {args.repeat}):")
    for name in single:
        wall = best[f"flight_{name}"]
        print(f"  {name:10s} {wall:7.3f} s  {wall / steps * 1e6:6.2f} us/paper step"
              f"  {wall / best['flight_bare']:5.2f}x bare")
    print(f"generation of 20 x 10 s flights on {os.cpu_count()} cores:")
    for name in generation:
        wall = best[f"generation_{name}"]
        print(f"  {name:10s} {wall:7.3f} s  {best['generation_python'] / wall:5.2f}x faster"
              " than python")
    print_ratios(ratios)
    if steal is not None:
        print(f"CPU time stolen by the host during the flights and generations: {steal:.0%}")
    print(f"CMA-ES generation of 256 in fast mode (band on): {cma_wall:.2f} s,"
          f" {cma_steps} steps; 100 generations ~ {cma_wall * 100 / 60:.1f} min")
    if args.json:
        with open(args.json, "w") as file:
            json.dump(figures, file, indent=2)


if __name__ == "__main__":
    main()
