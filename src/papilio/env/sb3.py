"""papilio's vector env as a stable-baselines3 VecEnv: SB3's envs in one Batch.

stable-baselines3 steps its own VecEnv API, whose envs restart in the step that
ends them, the ended episode's last observation in its info's
"terminal_observation"; ButterflyVectorEnv does so with autoreset_mode SAME_STEP.
``ButterflyVecEnv(num_envs, task, **arguments)`` (ButterflyVectorEnv's arguments)
hands its steps to SB3: the observations, the rewards (float32), the dones
(terminated or truncated) and one info dict per env (step_infos). It needs the rl
extra (``pip install ".[rl]"``: stable-baselines3 and torch); step_infos does not::

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor
    from papilio.env import sb3

    venv = VecMonitor(sb3.ButterflyVecEnv(8, "cruise"))  # VecMonitor: SB3's episode logs
    PPO("MlpPolicy", venv).learn(100_000)

One reset seed serves all the envs (SB3's seed(s) gives s, s + 1, ...: the first is
the vector env's); reset options likewise, the first env's.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium.vector import AutoresetMode

from papilio.env.vector import ButterflyVectorEnv

_FINAL = ("final_obs", "final_info")


def step_infos(info: dict, terminated: np.ndarray, truncated: np.ndarray) -> list[dict]:
    """SB3's per-env info dicts from a SAME_STEP vector env's info: each env's Python
    scalars; for an env whose episode the step ended, the ended episode's info
    (final_info) with "terminal_observation" (its last observation) and
    "TimeLimit.truncated" (truncated, not terminated), as SB3's DummyVecEnv gives."""
    keys = [key for key in info if key[0] != "_" and key not in _FINAL]
    infos = [{key: info[key][i].item() for key in keys} for i in range(len(terminated))]
    if "final_obs" in info:
        final = info["final_info"]
        for i in np.flatnonzero(info["_final_obs"]):
            infos[i] = {key: final[key][i].item() for key in final if key[0] != "_"}
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
    return infos


def __getattr__(name: str):
    if name == "ButterflyVecEnv":
        return _vec_env_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@functools.cache
def _vec_env_class() -> type:
    """ButterflyVecEnv, made on first use (stable-baselines3 imports torch)."""
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError as error:
        raise ImportError("papilio.env.sb3.ButterflyVecEnv needs stable-baselines3:"
                          " pip install '.[rl]'") from error

    class ButterflyVecEnv(VecEnv):
        """num_envs butterflies of one ButterflyVectorEnv (SAME_STEP) as SB3's VecEnv."""

        def __init__(self, num_envs: int = 1, task: str = "cruise", **arguments):
            self.vector = ButterflyVectorEnv(num_envs, task, **arguments,
                                             autoreset_mode=AutoresetMode.SAME_STEP)
            super().__init__(num_envs, self.vector.single_observation_space,
                             self.vector.single_action_space)
            self._actions = None

        def reset(self) -> np.ndarray:
            observation, info = self.vector.reset(seed=self._seeds[0],
                                                  options=self._options[0] or None)
            none = np.zeros(self.num_envs, dtype=bool)
            self.reset_infos = step_infos(info, none, none)
            self._reset_seeds()
            self._reset_options()
            return observation

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = actions

        def step_wait(self):
            observation, reward, terminated, truncated, info = self.vector.step(self._actions)
            return (observation, reward.astype(np.float32), terminated | truncated,
                    step_infos(info, terminated, truncated))

        def close(self) -> None:
            self.vector.close()

        def get_attr(self, attr_name: str, indices=None) -> list:
            return [getattr(self.vector, attr_name) for _ in self._get_indices(indices)]

        def set_attr(self, attr_name: str, value, indices=None) -> None:
            setattr(self.vector, attr_name, value)  # one vector env holds them all

        def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
            result = getattr(self.vector, method_name)(*method_args, **method_kwargs)
            return [result for _ in self._get_indices(indices)]

        def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
            return [False for _ in self._get_indices(indices)]

    return ButterflyVecEnv
