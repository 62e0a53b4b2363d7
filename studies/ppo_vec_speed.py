"""The PPO recipe's training envs timed side by side: --vec papilio (one ButterflyVectorEnv
through papilio.env.sb3) against --vec dummy (SB3's DummyVecEnv over gymnasium.make).

For cruise and waypoints, twice, alternating in one process: 8 envs at the recipe's 20 ms
control period, VecNormalize over each, stepped 500 times with small random actions
(uniform(-0.1, 0.1)), then PPO's learn(16384) with the recipe's policy settings; prints env
steps per second and PPO steps per second. Needs the rl extra.

    .venv/bin/python studies/ppo_vec_speed.py
"""

import importlib.util
import pathlib
import time

import numpy as np

STEPS, LEARN = 500, 16384


def main() -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    spec = importlib.util.spec_from_file_location(
        "ppo", pathlib.Path(__file__).with_name("ppo.py"))
    ppo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ppo)
    torch.set_num_threads(1)
    for task in ("cruise", "waypoints"):
        for repeat in range(2):
            for vec in ("papilio", "dummy"):
                args = ppo.arguments(["--task", task, "--vec", vec, "--envs", "8"])
                venv = VecNormalize(ppo.training_envs(args), gamma=args.gamma)
                venv.reset()
                rng = np.random.default_rng(0)
                start = time.perf_counter()
                for _ in range(STEPS):
                    venv.step(rng.uniform(-0.1, 0.1, (args.envs, 6)).astype(np.float32))
                env_rate = STEPS * args.envs / (time.perf_counter() - start)
                model = PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=256, seed=0,
                            device="cpu", verbose=0,
                            policy_kwargs={"log_std_init": args.log_std_init,
                                           "net_arch": {"pi": [64, 64], "vf": [64, 64]}})
                start = time.perf_counter()
                model.learn(LEARN)
                learn_rate = LEARN / (time.perf_counter() - start)
                print(f"{task} --vec {vec} repeat {repeat + 1}: {env_rate:.0f} env steps/s,"
                      f" PPO {learn_rate:.0f} steps/s", flush=True)
                venv.close()


if __name__ == "__main__":
    main()
