"""ButterflyEnv: one butterfly behind gymnasium's Env API."""

from __future__ import annotations

import math
import time

import gymnasium
import mujoco
import numpy as np

from papilio.env.rendering import VIEWER_FPS, has_display
from papilio.env.spec import ACTIONS, REASONS, STEP_LIMIT, EnvError, checked_actions
from papilio.env.vector import ButterflyVectorEnv
from papilio.flight.params import NUMERICAL, TIME
from papilio.physics import engine_timer


class ButterflyEnv(gymnasium.Env):
    """One butterfly: ButterflyVectorEnv's arguments but num_envs, and render_mode
    'rgb_array' or 'human' (MuJoCo's viewer; it needs a display).

    A step after the episode ended (terminated or truncated) raises EnvError: call
    reset(). Observations are float32 (k,), rewards float, info scalars.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 1000}

    def __init__(self, task: str = "waypoints", render_mode: str | None = None,
                 width: int = 480, height: int = 360, **arguments):
        if render_mode not in self.metadata["render_modes"] + [None]:
            raise EnvError(f"render_mode must be None, 'rgb_array' or 'human',"
                           f" got {render_mode!r}")
        if render_mode == "human" and not has_display():
            raise EnvError("render_mode 'human' opens MuJoCo's viewer, which needs a display"
                           " (DISPLAY is not set): use 'rgb_array', or run under a virtual"
                           " display such as Xvfb")
        if "num_envs" in arguments:
            raise EnvError("ButterflyEnv flies one butterfly: use ButterflyVectorEnv for"
                           " num_envs")
        self.vector = ButterflyVectorEnv(
            1, task, render_mode="rgb_array" if render_mode else None, width=width,
            height=height, **arguments)
        self.action_space = self.vector.single_action_space
        self.observation_space = self.vector.single_observation_space
        self.dt = self.vector.dt
        """An env step's flight time, s (the control period)."""
        self.metadata = {**self.metadata, "render_fps": self.vector.metadata["render_fps"]}
        self.render_mode = render_mode
        self._ended: bool | None = None  # None: not reset yet
        self._viewer = self._viewer_data = None
        self._wall_start = 0.0
        self._last_sync = -math.inf

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.vector.np_random = self.np_random
        observation, info = self.vector.reset(options=options)
        self._ended = False
        self._wall_start, self._last_sync = time.perf_counter(), -math.inf
        if self.render_mode == "human":
            self.render()
            # real time runs from the first frame shown: opening the viewer (its textures
            # and meshes loaded) takes wall time that the episode has not flown
            self._wall_start = time.perf_counter()
        return observation[0], _scalars(info)

    @engine_timer.untimed
    def step(self, action):
        self.vector._open()
        if self._ended is None:
            raise EnvError("call reset() before the first step()")
        if self._ended:
            raise EnvError("the episode has ended (terminated or truncated): call reset()"
                           " to start the next one")
        result = self._step_one(checked_actions(action, (len(ACTIONS),)))
        self._ended = result[2] or result[3]
        if self.render_mode == "human":
            self.render()
        return result

    def _step_one(self, action: np.ndarray) -> tuple:
        """The vector env's _step of this one butterfly, its bookkeeping in Python
        scalars (a handful of numpy calls beside the physics): the same observation,
        reward, ends and info (tests/test_env.py holds the two together)."""
        vector = self.vector
        failed = vector._advance(action[None], None)
        vector._elapsed[0] += 1
        row, column = vector._plugin[0], vector._columns
        observation = (row[column["inputs"]] * vector._inverse_scale).astype(np.float32)
        bad = failed is not None or not np.isfinite(observation).all()
        reward, *terms = row[column["reward"]].tolist()  # the drive's (reward.c)
        status = int(row[column["status"]])
        timed_out = bool(vector._time[0] >= vector._time_limit)
        terminated = bool(vector._ends[status]) or bad
        truncated = not terminated and (timed_out or (
            vector.max_episode_steps is not None
            and vector._elapsed[0] >= vector.max_episode_steps))
        if bad:  # a failed step earns nothing; a state no longer finite observes zeros
            observation[:] = 0.0
            reward, terms = 0.0, [0.0] * len(terms)
        reason = (NUMERICAL if bad else REASONS[vector._status_reason[status]]) if terminated \
            else (TIME if timed_out else STEP_LIMIT) if truncated else ""
        vector._done[0] = vector._any_done = terminated or truncated
        info = {"reason": reason, "numerical_failure": reason == NUMERICAL,
                "is_success": reason == REASONS[vector._success]}
        if vector.ntarget and not vector.moving:
            info["points_passed"] = int(row[column["next"]])
        for name, value in zip(vector.task.reward_names, terms):
            info[f"reward_{name}"] = value
        return observation, reward, terminated, truncated, info

    def render(self):
        """rgb_array: the frame (height, width, 3) uint8; human: the viewer shows the
        state (at most VIEWER_FPS times a second, waiting for real time), None."""
        if self.render_mode == "rgb_array":
            return self.vector.render_frame(0)
        if self.render_mode == "human":
            self._show()
        return None

    def _show(self) -> None:
        """Bring MuJoCo's viewer up to the env's state, paced to real time."""
        from mujoco import viewer as mjviewer

        self.vector._open()
        behind = float(self.vector._time[0]) - (time.perf_counter() - self._wall_start)
        if behind > 0:
            time.sleep(behind)
        now = time.perf_counter()
        if self._viewer is not None and now - self._last_sync < 1.0 / VIEWER_FPS:
            return
        self._last_sync = now
        if self._viewer is None:
            self._viewer_data = self.vector.scene_data(0, mujoco.MjData(self.vector.model))
            self._viewer = mjviewer.launch_passive(self.vector.model, self._viewer_data,
                                                   show_left_ui=False, show_right_ui=False)
            self._viewer.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            self._viewer.cam.trackbodyid = self.vector.butterfly.body_id
            self._viewer.cam.distance = 0.6
        if not self._viewer.is_running():
            return
        with self._viewer.lock():
            self.vector.scene_data(0, self._viewer_data)
            self._viewer.user_scn.ngeom = 0
            self.vector.draw_course(self._viewer.user_scn, 0)
        self._viewer.sync()

    def close(self):
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = self._viewer_data = None
        self.vector.close()

    def __getstate__(self) -> dict:
        saved = self.__dict__.copy()
        saved["_viewer"] = saved["_viewer_data"] = None  # a window does not travel
        return saved


def _scalars(info: dict[str, np.ndarray]) -> dict:
    """The vector env's info of one butterfly as Python scalars (masks dropped)."""
    return {key: value[0].item() for key, value in info.items() if key[0] != "_"}
