"""How often random strokes blow a flight up, by time step and correction.

The gymnasium environment's actions set the stroke's amplitude and offset and the
feathering every 1 ms with no rate limit, so an agent exploring at random asks for
strokes far outside the flapping curve's (wings at up to seven times its rate, the
body spinning at hundreds of rad/s), where the fast mode's bounds do not hold. This
script steps ButterflyVectorEnv(256, "waypoints") with uniform random actions for
REPEATS episodes of 0.3 s, at the fast mode's step and settings, at the same step
without the midpoint pose, and at the earlier fast mode (four paper steps, no
corrections), and counts the flights that end on a MuJoCo warning (a blow-up),
per million env steps:

    .venv/bin/python studies/random_strokes.py [--seeds 0 1 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

import numpy as np

from papilio import env
from papilio.config import schema as config, fast
from papilio.tasks import fitness

ENVS, STEPS, REPEATS = 256, 300, 10


def settings() -> dict[str, config.RunConfig]:
    paper = env.run_config_for("waypoints", "swallowtail", env.DEFAULT_DURATION_S, False)
    quick = fast.apply(paper)

    def at(multiple: int, aero_params) -> config.RunConfig:
        return dataclasses.replace(
            quick, flight=dataclasses.replace(quick.flight,
                                              dt_s=multiple * fitness.PAPER_DT_S),
            aero=aero_params)

    return {"fast mode (6 paper steps, midpoint pose, momentum hold)": quick,
            "6 paper steps, the step's pose, momentum hold":
                at(6, dataclasses.replace(quick.aero, pose="step")),
            "4 paper steps, no corrections (the fast mode until 2026-12-20)":
                at(4, fast.corrected(quick.aero, on=False))}


def blowups(run_config, seed: int) -> tuple[int, int]:
    """(flights that blew up, env steps) over REPEATS episodes of random actions."""
    vector = env.ButterflyVectorEnv(ENVS, "waypoints", run_config=run_config)
    rng = np.random.default_rng(seed)
    count = 0
    for repeat in range(REPEATS):
        vector.reset(seed=seed * REPEATS + repeat)
        warned = np.zeros(ENVS, dtype=bool)
        for _ in range(STEPS):
            vector.step(rng.uniform(-1, 1, (ENVS, len(env.ACTIONS))))
            now = vector.sim.warning[:, :, 1].sum(axis=1) > 0
            count += int((now & ~warned).sum())  # a warned flight restarts next step
            warned = now
    vector.close()
    return count, ENVS * STEPS * REPEATS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args()
    rows = []
    for name, run_config in settings().items():
        counts = [blowups(run_config, seed) for seed in args.seeds]
        total, steps = sum(c for c, _ in counts), sum(s for _, s in counts)
        rows.append({"setting": name, "blowups": [c for c, _ in counts], "env_steps": steps})
        print(f"{name}: {total} blow-ups in {steps} env steps"
              f" ({total / steps * 1e6:.2f} per million; by seed {[c for c, _ in counts]})",
              flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
