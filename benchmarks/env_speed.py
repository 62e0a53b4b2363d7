"""Throughput of papilio.env: environment steps per second, beside gymnasium's HalfCheetah-v5.

An environment step is one control period (1 ms) of every butterfly, physics
included (papilio.aero, papilio.drive's external commands, the observation and
the reward). In one process, alternating so that all see the same machine:

- the single env, ``gymnasium.make("papilio/Waypoints-v0")`` with gymnasium's
  wrappers, stepping random actions and resetting at each episode's end, as an
  RL library steps it, beside ``gymnasium.make("HalfCheetah-v5")`` stepped alike
  (where gymnasium's MuJoCo envs can be made);
- ButterflyVectorEnv(n, "waypoints") stepping random actions, at the fast
  mode's time step and at the paper's, and the bare Batch.rollout of the same
  simulations for the physics alone, stepped in calls of 1, 10 and 300 control
  periods (what the calls cost), and MuJoCo's mj_step of the model on one
  thread (what a step costs), these without the mujoco package's timer, as the
  env's own steps run (papilio.physics.engine_timer);
- mj_step on one thread with a control period of 1 step and of 1 000 (period_cost_us:
  what the drive's work at a period's end costs):

    .venv/bin/python benchmarks/env_speed.py [--envs 256] [--steps 300] [--single-steps 5000]
                                             [--repeat 3] [--json out.json] [--baseline FILE]

--baseline times the vector env of another commit beside this one (the vector env
alone), in the same
process and over the same installed package (its tasks and compiled plugins, so only
a change to the Python of papilio.env compares so):
``git show COMMIT:src/papilio/env/vector.py > /tmp/vector_before.py``.
"""

import argparse
import dataclasses
import importlib.util
import json
import math
import os
import time

import gymnasium
import mujoco
import numpy as np

from papilio import env
from papilio.physics import engine_timer

try:
    from flight_speed import cpu_name
except ImportError:  # run from elsewhere
    import platform

    def cpu_name() -> str:
        return platform.processor() or platform.machine()

REFERENCE = "HalfCheetah-v5"
"""gymnasium's MuJoCo env the single env is timed beside."""


def single_throughput(made: gymnasium.Env, steps: int, rng: np.random.Generator) -> float:
    """Environment steps per second of one env made with gymnasium.make, random
    actions drawn beforehand, reset at each episode's end (the resets counted in)."""
    space = made.action_space
    actions = rng.uniform(space.low, space.high, (steps, *space.shape)).astype(space.dtype)
    made.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = made.step(action)
        if terminated or truncated:
            made.reset()
    return steps / (time.perf_counter() - start)


def throughput(vector: env.ButterflyVectorEnv, steps: int, rng: np.random.Generator
               ) -> tuple[float, float]:
    """(environment steps per second, physics-only steps per second)."""
    vector.reset(seed=0)
    space = vector.action_space
    actions = rng.uniform(-1, 1, (steps, *space.shape)).astype(space.dtype)
    start = time.perf_counter()
    for action in actions:
        vector.step(action)
    wall = time.perf_counter() - start
    vector.reset(seed=0)
    with engine_timer.off():
        start = time.perf_counter()
        for _ in range(steps):
            vector.sim.rollout(vector.control_steps, record=())
        physics = time.perf_counter() - start
    return vector.num_envs * steps / wall, vector.num_envs * steps / physics


def physics_by_call(vector: env.ButterflyVectorEnv, steps: int) -> dict[int, float]:
    """Environment steps per second of the physics alone, stepped k control
    periods per Batch.rollout call, for k in 1, 10 and steps."""
    rates = {}
    with engine_timer.off():
        for periods in (1, 10, steps):
            vector.reset(seed=0)
            start = time.perf_counter()
            for _ in range(steps // periods):
                vector.sim.rollout(periods * vector.control_steps, record=())
            rates[periods] = vector.num_envs * (steps // periods) * periods / (
                time.perf_counter() - start)
    return rates


def step_cost_us(vector: env.ButterflyVectorEnv, steps: int = 5000) -> float:
    """One thread's mj_step of the vector env's model from its start, us a step."""
    data = mujoco.MjData(vector.model)
    data.qpos[:], data.qvel[:] = vector.flights.initial_qpos(), vector.flights.initial_qvel()
    mujoco.mj_forward(vector.model, data)
    with engine_timer.off():
        start = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(vector.model, data)
        return (time.perf_counter() - start) / steps * 1e6


def period_cost_us(steps: int = 2000, repeat: int = 7) -> dict[int, float]:
    """One thread's mj_step of the env's butterfly (fast mode), us a step, with a control
    period of 1 step and of 1 000: what the drive's work at a period's end (the commands,
    the observation, the reward) costs, the difference over one period."""
    models = {}
    for period in (1, 1000):
        rc = env.run_config_for("waypoints", duration_s=10.0)
        rc = dataclasses.replace(rc, flight=dataclasses.replace(
            rc.flight, control_dt_s=period * rc.flight.dt_s))
        vector = env.ButterflyVectorEnv(1, "waypoints", run_config=rc, nthread=1)
        models[period] = (vector.model, vector.flights.initial_qpos())
    best = {}
    with engine_timer.off():
        for _ in range(repeat):
            for period, (model, qpos) in models.items():
                data = mujoco.MjData(model)
                data.qpos[:] = qpos
                start = time.perf_counter()
                mujoco.mj_step(model, data, nstep=steps)
                best[period] = min(best.get(period, math.inf),
                                   (time.perf_counter() - start) / steps * 1e6)
    return best


def reference_env() -> tuple[gymnasium.Env | None, str]:
    """gymnasium.make(REFERENCE), or None and why it cannot be made here."""
    try:
        return gymnasium.make(REFERENCE), ""
    except Exception as error:  # gymnasium's MuJoCo envs are optional
        return None, f"{type(error).__name__}: {error}"


def baseline_module(path: str):
    """The vector env module of another commit, loaded from path."""
    spec = importlib.util.spec_from_file_location("papilio_env_baseline", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--steps", type=int, default=300, help="vector env steps per timing")
    parser.add_argument("--single-steps", type=int, default=5000,
                        help="single env steps per timing")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json")
    parser.add_argument("--baseline",
                        help="a papilio/env/vector.py of another commit to time beside this one")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    singles = {"papilio/Waypoints-v0": gymnasium.make("papilio/Waypoints-v0")}
    reference, why = reference_env()
    if reference is not None:
        singles[REFERENCE] = reference
    vectors = {"fast": env.ButterflyVectorEnv(args.envs, "waypoints", use_fast=True),
               "paper": env.ButterflyVectorEnv(args.envs, "waypoints", use_fast=False)}
    if args.baseline:
        baseline = baseline_module(args.baseline)
        vectors["baseline fast"] = baseline.ButterflyVectorEnv(args.envs, "waypoints",
                                                               use_fast=True)
    single_best = {name: 0.0 for name in singles}
    best = {name: (0.0, 0.0) for name in vectors}
    calls = {name: {} for name in vectors}
    step_us = {name: float("inf") for name in vectors}
    for _ in range(args.repeat):  # alternating, so that all see the same machine
        for name, made in singles.items():
            single_best[name] = max(single_best[name],
                                    single_throughput(made, args.single_steps, rng))
        for name, vector in vectors.items():
            rates = throughput(vector, args.steps, rng)
            best[name] = tuple(max(a, b) for a, b in zip(best[name], rates))
            for periods, rate in physics_by_call(vector, args.steps).items():
                calls[name][periods] = max(calls[name].get(periods, 0.0), rate)
            step_us[name] = min(step_us[name], step_cost_us(vector))
    figures = {"date": time.strftime("%Y-%m-%d"), "machine": f"{cpu_name()}, {os.cpu_count()} CPUs",
               "mujoco": mujoco.__version__, "gymnasium": gymnasium.__version__,
               "envs": args.envs, "baseline": args.baseline,
               "single_env_steps_per_s": single_best}
    if reference is None:
        figures["reference_missing"] = why
        print(f"{REFERENCE} cannot be made here ({why}): the single env is timed alone")
    for name, rate in single_best.items():
        print(f"single env {name:22s}: {rate:9.0f} env steps/s, best of {args.repeat}")
    for name, (steps, physics) in best.items():
        dt = vectors[name].run_config.flight.dt_s
        figures[name] = {"dt_s": dt, "env_steps_per_s": steps,
                         "physics_only_env_steps_per_s": physics,
                         "physics_by_periods_per_call": calls[name],
                         "mj_step_one_thread_us": step_us[name]}
        by_call = ", ".join(f"{rate:.0f} ({periods} per call)"
                            for periods, rate in calls[name].items())
        print(f"{name} dt {dt:.3g} s, {args.envs} envs: {steps:9.0f} env steps/s"
              f" (the physics alone: {physics:9.0f}; by call: {by_call}; mj_step on one"
              f" thread {step_us[name]:.2f} us), best of {args.repeat}")
    periods = period_cost_us()
    figures["mj_step_us_by_control_period_steps"] = periods
    print(f"mj_step, one thread, a control period of 1 step: {periods[1]:.3f} us; of 1000:"
          f" {periods[1000]:.3f} us (the drive's work at a period's end:"
          f" {periods[1] - periods[1000]:.3f} us)")
    if args.json:
        with open(args.json, "w") as file:
            json.dump(figures, file, indent=2)


if __name__ == "__main__":
    main()
