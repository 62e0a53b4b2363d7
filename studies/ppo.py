"""PPO (stable-baselines3) learning papilio/Cruise-v0, Waypoints-v0 or Follow-v0 through the env.

The registered env's reward, ends and observations, with two choices of the recipe's own:

  - a longer control period (--control-ms, 20 ms: an episode of 5 s is 250 steps, not
    5 000), passed as the env's run_config (run_config_for's, flight.control_dt_s
    replaced; the fast mode's step and STROKE_RATES kept), so that a discount of 0.98
    looks about 1 s ahead (ten wingbeats) and an exploring action holds for a fifth of
    a wingbeat instead of averaging out over 1 ms steps;
  - VecNormalize on the observations and rewards, and a small initial exploration
    (--log-std-init -2: each action's standard deviation 0.14 of its half-range; at
    -1, 0.37, the exploring butterflies fell sooner than the zero action's and the
    cruise learned slower, 2026-12-21); the policy's actions go to the env as they are.

It trains --steps env steps on --envs envs (--vec papilio, the default: one
ButterflyVectorEnv that restarts an ended butterfly in the step that ended it, as SB3
wants, through papilio.env.sb3; --vec dummy: SB3's DummyVecEnv over gymnasium.make's
envs), evaluates the deterministic policy every
--eval-every steps on the episodes of --eval-seeds (the same seeds the zero action
flies), and writes into --out: curve.csv (steps, training wall time, the training
episodes' mean return, the deterministic return and flight time), result.json (the
recipe, the figures, the zero action's), curve.png, model.zip and vecnormalize.pkl.

    .venv/bin/python studies/ppo.py --task cruise --steps 300000 --out runs/ppo/cruise
    .venv/bin/python studies/ppo.py --task waypoints --steps 600000 --seed 1 --out runs/ppo/waypoints
    .venv/bin/python studies/ppo.py --task follow --steps 300000 --out runs/ppo/follow

--evaluate flies a saved policy and the zero action again on other seeds
(--eval-seeds), into evaluation.json, training nothing.

It needs the rl extra (pip install ".[rl]"); the helpers above train() need only gymnasium.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import pathlib
import time

import gymnasium
import numpy as np

from papilio import env
from papilio.config import schema as config
from papilio.flight.params import COMPLETE, TIME

TASK_IDS = {task: env_id for env_id, task in env.ENVS.items()}
"""The tasks this recipe trains, and their registered ids."""
CONTROL_MS = 20.0
"""The recipe's control period, ms (the env's default is 1 ms)."""
EVAL_SEEDS = tuple(range(1000, 1010))
"""reset() seeds of the evaluation episodes (training draws its own from --seed)."""
CRITERION = 1.5
"""The deterministic policy's mean return must reach this many times the zero action's,
each of its episodes flown whole."""
WHOLE = (TIME, COMPLETE)
"""The ends of an episode flown whole: the flight time reached, or the course's last point
passed (not out of the altitude band, not a numerical failure)."""


def run_config(task: str, control_ms: float = CONTROL_MS,
               duration_s: float = env.DEFAULT_DURATION_S) -> config.RunConfig:
    """The env's run config (papilio.env.run_config_for) with a control period of
    control_ms (a whole number of physics steps, ms); raises env.EnvError naming
    the field otherwise."""
    if task not in TASK_IDS:
        raise env.EnvError(f"task must be one of {', '.join(TASK_IDS)}, got {task!r}")
    base = env.run_config_for(task, duration_s=duration_s)
    control_dt_s = control_ms / 1e3
    steps = control_dt_s / base.flight.dt_s
    if not (math.isfinite(control_ms) and round(steps) >= 1
            and math.isclose(steps, round(steps), rel_tol=1e-6)):
        raise env.EnvError(f"control_ms must be a whole multiple of the physics step"
                           f" ({base.flight.dt_s * 1e3:g} ms), got {control_ms!r}")
    rc = dataclasses.replace(base, flight=dataclasses.replace(base.flight,
                                                              control_dt_s=control_dt_s))
    rc.validate()
    return rc


def make_env(task: str, control_ms: float = CONTROL_MS) -> gymnasium.Env:
    """The registered env of task, flying run_config(task, control_ms)."""
    return gymnasium.make(TASK_IDS[task], run_config=run_config(task, control_ms))


def evaluate(flight_env: gymnasium.Env, policy, seeds=EVAL_SEEDS) -> dict[str, np.ndarray]:
    """Fly one whole episode per seed with policy (observation -> action (6,));
    returns, each episode's return, flight time (s) and end reason, (len(seeds),)."""
    returns, times, reasons = [], [], []
    dt = flight_env.unwrapped.dt
    for seed in seeds:
        observation, _ = flight_env.reset(seed=int(seed))
        total, steps = 0.0, 0
        while True:
            observation, reward, terminated, truncated, info = flight_env.step(policy(observation))
            total, steps = total + reward, steps + 1
            if terminated or truncated:
                break
        returns.append(total)
        times.append(steps * dt)
        reasons.append(info["reason"])
    return {"return": np.array(returns), "time_s": np.array(times), "reason": np.array(reasons)}


def episodes(flown: dict[str, np.ndarray]) -> dict:
    """evaluate()'s episodes, JSON-ready, with their mean return."""
    return {**{key: value.tolist() for key, value in flown.items()},
            "mean_return": float(flown["return"].mean())}


def zero_action(observation) -> np.ndarray:
    """The baseline: the flapping curve unmodulated, feathering 0, every step."""
    return np.zeros(len(env.ACTIONS))


def arguments(argv=None) -> argparse.Namespace:
    """The command line, checked (argparse errors name the flag)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", choices=sorted(TASK_IDS), default="cruise")
    parser.add_argument("--steps", type=int, default=200_000, help="env steps to train")
    parser.add_argument("--envs", type=int, default=8, help="envs stepped together")
    parser.add_argument("--control-ms", type=float, default=CONTROL_MS,
                        help="control period, ms (a multiple of the physics step)")
    parser.add_argument("--gamma", type=float, default=0.98, help="discount per env step")
    parser.add_argument("--log-std-init", type=float, default=-2.0,
                        help="initial log standard deviation of the actions")
    parser.add_argument("--n-steps", type=int, default=256,
                        help="steps per env per rollout")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--vec", choices=("papilio", "dummy"), default="papilio",
                        help="the training envs: one papilio vector env (papilio.env.sb3) or"
                             " SB3's DummyVecEnv over single envs")
    parser.add_argument("--eval-every", type=int, default=20_000, help="env steps")
    parser.add_argument("--eval-seeds", type=int, nargs="+", default=list(EVAL_SEEDS))
    parser.add_argument("--out", type=pathlib.Path, default=None,
                        help="output folder (default runs/ppo/<task>)")
    parser.add_argument("--evaluate", action="store_true",
                        help="train nothing: fly --out's saved policy and the zero action on"
                             " --eval-seeds, into --out/evaluation.json")
    args = parser.parse_args(argv)
    for name in ("steps", "envs", "n_steps", "eval_every"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1, got"
                         f" {getattr(args, name)}")
    if not 0 < args.gamma <= 1:
        parser.error(f"--gamma must be in (0, 1], got {args.gamma}")
    try:
        run_config(args.task, args.control_ms)
    except env.EnvError as error:
        parser.error(f"--control-ms: {error}")
    args.out = args.out or pathlib.Path("runs") / "ppo" / args.task
    return args


def deterministic(model, norm):
    """observation (k,) -> the action (6,) of model's mean, on observations normalised as
    norm (a VecNormalize) normalises them, its statistics as they stand."""
    def policy(observation):
        return model.predict(norm.normalize_obs(observation[None]), deterministic=True)[0][0]
    return policy


def training_envs(args: argparse.Namespace):
    """SB3's VecEnv of args.envs training envs: --vec papilio, one ButterflyVectorEnv
    (papilio.env.sb3, in SB3's VecMonitor for its episode logs); --vec dummy, SB3's
    DummyVecEnv over gymnasium.make's envs."""
    if args.vec == "papilio":
        from stable_baselines3.common.vec_env import VecMonitor

        from papilio.env import sb3
        return VecMonitor(sb3.ButterflyVecEnv(args.envs, args.task,
                                              run_config=run_config(args.task, args.control_ms)))
    from stable_baselines3.common.env_util import make_vec_env
    return make_vec_env(lambda: make_env(args.task, args.control_ms), n_envs=args.envs,
                        seed=args.seed)


def train(args: argparse.Namespace) -> dict:
    """PPO as the module says; writes args.out's files and returns result.json's content."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    seeds = args.eval_seeds
    eval_env = make_env(args.task, args.control_ms)
    zero = evaluate(eval_env, zero_action, seeds)
    vec = VecNormalize(training_envs(args), gamma=args.gamma)
    model = PPO("MlpPolicy", vec, n_steps=args.n_steps,
                batch_size=min(256, args.n_steps * args.envs), n_epochs=10,
                gamma=args.gamma, gae_lambda=0.95, learning_rate=3e-4, clip_range=0.2,
                policy_kwargs={"log_std_init": args.log_std_init,
                               "net_arch": {"pi": [64, 64], "vf": [64, 64]}},
                seed=args.seed, device="cpu", verbose=0)

    policy = deterministic(model, vec)
    rows, start = [], time.perf_counter()

    class Curve(BaseCallback):
        """A row of curve.csv every eval_every steps (evaluation time excluded from wall_s)."""

        def __init__(self):
            super().__init__()
            self.next_eval, self.paused = 0, 0.0

        def _on_step(self) -> bool:
            if self.next_eval <= self.num_timesteps < args.steps:  # the last row: after learn()
                paused = time.perf_counter()
                flown = evaluate(eval_env, policy, seeds)
                episodes = [info["r"] for info in self.model.ep_info_buffer]
                rows.append({"steps": self.num_timesteps,
                             "wall_s": round(paused - start - self.paused, 1),
                             "train_return": float(np.mean(episodes)) if episodes else math.nan,
                             "return": float(flown["return"].mean()),
                             "time_s": float(flown["time_s"].mean())})
                print(rows[-1], flush=True)
                self.paused += time.perf_counter() - paused
                self.next_eval += args.eval_every
            return True

    curve = Curve()
    model.learn(total_timesteps=args.steps, callback=curve)
    wall_s = time.perf_counter() - start - curve.paused
    final = evaluate(eval_env, policy, seeds)
    rows.append({"steps": model.num_timesteps, "wall_s": round(wall_s, 1),
                 "train_return": float(np.mean([i["r"] for i in model.ep_info_buffer])),
                 "return": float(final["return"].mean()), "time_s": float(final["time_s"].mean())})
    model.save(args.out / "model.zip")
    vec.save(str(args.out / "vecnormalize.pkl"))
    result = {
        "task": args.task, "env_id": TASK_IDS[args.task], "control_ms": args.control_ms,
        "steps": model.num_timesteps, "envs": args.envs, "gamma": args.gamma,
        "log_std_init": args.log_std_init, "n_steps": args.n_steps, "seed": args.seed,
        "vec": args.vec,
        "eval_seeds": list(seeds), "train_wall_s": round(wall_s, 1),
        "episode_s": eval_env.unwrapped.vector.run_config.flight.duration_s,
        "policy": episodes(final), "zero_action": episodes(zero)}
    result["ratio"] = result["policy"]["mean_return"] / result["zero_action"]["mean_return"]
    result["whole_episodes"] = int(sum(r in WHOLE for r in final["reason"]))
    result["criterion_met"] = bool(result["ratio"] >= CRITERION
                                   and result["whole_episodes"] == len(seeds))
    write(args.out, rows, result)
    return result


def evaluate_saved(args: argparse.Namespace) -> dict:
    """The saved policy of args.out (train()'s model.zip, vecnormalize.pkl) and the zero
    action on args.eval_seeds; writes args.out/evaluation.json and returns its content."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    saved = json.loads((args.out / "result.json").read_text())
    if (saved["task"], saved["control_ms"]) != (args.task, args.control_ms):
        raise SystemExit(f"{args.out} holds a policy of --task {saved['task']} --control-ms"
                         f" {saved['control_ms']:g}: pass those")
    flight_env = make_env(args.task, args.control_ms)
    model = PPO.load(args.out / "model.zip", device="cpu")
    norm = VecNormalize.load(str(args.out / "vecnormalize.pkl"),
                             DummyVecEnv([lambda: make_env(args.task, args.control_ms)]))
    policy = deterministic(model, norm)
    flown = {name: evaluate(flight_env, fly, args.eval_seeds)
             for name, fly in (("policy", policy), ("zero_action", zero_action))}
    result = {"eval_seeds": list(args.eval_seeds), **{
        name: {"mean_return": float(f["return"].mean()), "mean_time_s": float(f["time_s"].mean()),
               "whole_episodes": int(sum(r in WHOLE for r in f["reason"])),
               "reasons": sorted(set(f["reason"].tolist()))} for name, f in flown.items()}}
    result["ratio"] = result["policy"]["mean_return"] / result["zero_action"]["mean_return"]
    (args.out / "evaluation.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def write(out: pathlib.Path, rows: list[dict], result: dict) -> None:
    """curve.csv, result.json and curve.png into out."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    with open(out / "curve.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    (out / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    steps = [row["steps"] for row in rows]
    figure, axis = plt.subplots(figsize=(6, 3.5))
    axis.plot(steps, [row["train_return"] for row in rows], label="training episodes (mean)")
    axis.plot(steps, [row["return"] for row in rows], marker="o", label="deterministic policy")
    zero = result["zero_action"]["mean_return"]
    axis.axhline(zero, color="grey", linestyle="--", label="zero action")
    axis.axhline(CRITERION * zero, color="grey", linestyle=":", label=f"{CRITERION} x zero action")
    axis.set_xlabel("env steps")
    axis.set_ylabel("return")
    axis.set_title(f"PPO on {result['env_id']}, {result['control_ms']:g} ms control period")
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(out / "curve.png", dpi=120)
    plt.close(figure)


def main(argv=None) -> None:
    args = arguments(argv)
    if args.evaluate:
        print(json.dumps(evaluate_saved(args), indent=2))
        return
    result = train(args)
    print(json.dumps({key: result[key] for key in ("task", "steps", "train_wall_s", "ratio",
                                                   "whole_episodes", "criterion_met")}))
    print("policy", result["policy"]["mean_return"], "zero action",
          result["zero_action"]["mean_return"])


if __name__ == "__main__":
    main()
