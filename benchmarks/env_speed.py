"""Throughput of papilio.env's vector environment: environment steps per second.

An environment step is one control period (1 ms) of every butterfly, physics
included (papilio.aero, papilio.drive's external commands, the observation and
the reward). Times ButterflyVectorEnv(n, "waypoints") stepping random actions,
at the fast mode's time step and at the paper's, alternating in one process,
and the bare Batch.rollout of the same simulations for the physics alone:

    .venv/bin/python benchmarks/env_speed.py [--envs 256] [--steps 300] [--repeat 3]
"""

import argparse
import json
import os
import time

import mujoco
import numpy as np

from papilio import env

try:
    from flight_speed import cpu_name
except ImportError:  # run from elsewhere
    import platform

    def cpu_name() -> str:
        return platform.processor() or platform.machine()


def throughput(vector: env.ButterflyVectorEnv, steps: int, rng: np.random.Generator
               ) -> tuple[float, float]:
    """(environment steps per second, physics-only steps per second)."""
    vector.reset(seed=0)
    actions = rng.uniform(-1, 1, (steps, vector.num_envs, len(env.ACTIONS)))
    start = time.perf_counter()
    for action in actions:
        vector.step(action)
    wall = time.perf_counter() - start
    vector.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        vector.sim.rollout(vector.control_steps, record=())
    physics = time.perf_counter() - start
    return vector.num_envs * steps / wall, vector.num_envs * steps / physics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    vectors = {"fast": env.ButterflyVectorEnv(args.envs, "waypoints", use_fast=True),
               "paper": env.ButterflyVectorEnv(args.envs, "waypoints", use_fast=False)}
    best = {name: (0.0, 0.0) for name in vectors}
    for _ in range(args.repeat):  # alternating, so that both see the same machine
        for name, vector in vectors.items():
            rates = throughput(vector, args.steps, rng)
            best[name] = tuple(max(a, b) for a, b in zip(best[name], rates))
    figures = {"date": time.strftime("%Y-%m-%d"), "machine": f"{cpu_name()}, {os.cpu_count()} CPUs",
               "mujoco": mujoco.__version__, "envs": args.envs}
    for name, (steps, physics) in best.items():
        dt = vectors[name].run_config.flight.dt_s
        figures[name] = {"dt_s": dt, "env_steps_per_s": steps,
                         "physics_only_env_steps_per_s": physics}
        print(f"{name:5s} dt {dt:.3g} s, {args.envs} envs: {steps:9.0f} env steps/s"
              f" (the physics alone: {physics:9.0f}), best of {args.repeat}")
    if args.json:
        with open(args.json, "w") as file:
            json.dump(figures, file, indent=2)


if __name__ == "__main__":
    main()
