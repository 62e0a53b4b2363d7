"""ButterflyVectorEnv: many butterflies in one mujoco.batch.Batch behind the vector env API."""

from __future__ import annotations

import dataclasses
import math
import os

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from mujoco import batch as mjbatch

from papilio.compiled import drive
from papilio.config import factory
from papilio.config import schema as config
from papilio.control import signals
from papilio.env.rendering import Frames, add_course, quiet_mujoco
from papilio.env.spec import (ACTIONS, DEFAULT_DURATION_S, ENVS, INFO_KEYS,
                              OBSERVATION_BOUNDS, REASONS, STEP_LIMIT,
                              TIME_ROUNDING_S, EnvError, check_arguments,
                              checked_actions, checked_reset_options, run_config_for)
from papilio.flight import course
from papilio.flight.params import NUMERICAL, TIME
from papilio.physics import engine_timer
from papilio.tasks import registry as tasks


class ButterflyVectorEnv(gymnasium.vector.VectorEnv):
    """num_envs butterflies, one simulation each of one Batch, stepped together.

    Args:
      num_envs: butterflies.
      task: 'cruise', 'waypoints' or 'follow'.
      preset: the butterfly (default the swallowtail, whose quasi-steady wings carry it).
      duration_s: an episode's flight time, s.
      use_fast: the fast mode's step (default) or the paper's.
      targets_m: a fixed course for every episode, (K, 3) m; None: a random one
        (papilio.flight.course.draw) for each episode (waypoints).
      nthread: Batch threads (0: one per CPU, at most one per butterfly).
      run_config: the config to fly instead of run_config_for(task, preset,
        duration_s, use_fast)'s: one of that shape with another step, servos or
        air (studies/random_strokes.py compares steps so).
      render_mode: None or 'rgb_array' (render() gives one frame per butterfly).
      width, height: the frames' size, pixels.
      max_episode_steps: truncate an episode after this many steps (None: at
        the flight time alone); gymnasium.make_vec passes the registered one.
      start_spread_m_s: the start velocity's random offset along x and z, m/s
        (None: the config's task.start_spread_m_s; 0: none).
      autoreset_mode: gymnasium's NEXT_STEP (default): the step after an episode
        ends resets it and returns its first observation (reward 0); or SAME_STEP:
        the step that ends it resets it too, returning the new episode's first
        observation and info, the ended one's in info["final_obs"] and
        info["final_info"] (masks "_final_obs", "_final_info"), as gymnasium's
        SyncVectorEnv does (what stable-baselines3's VecEnv expects).
    Observations are float32 (n, k), rewards float64 (n,), as the module says.
    """

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP,
                "render_modes": ["rgb_array"], "render_fps": 1000}

    def __init__(self, num_envs: int = 1, task: str = "waypoints", preset: str = "swallowtail",
                 duration_s: float = DEFAULT_DURATION_S, use_fast: bool = True,
                 targets_m=None, nthread: int = 0, run_config: config.RunConfig | None = None,
                 render_mode: str | None = None, width: int = 480, height: int = 360,
                 max_episode_steps: int | None = None, start_spread_m_s: float | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP):
        check_arguments(num_envs, task, render_mode, max_episode_steps, autoreset_mode)
        self._same_step = AutoresetMode(autoreset_mode) == AutoresetMode.SAME_STEP
        self.metadata = {**self.metadata, "autoreset_mode": AutoresetMode(autoreset_mode)}
        run_config = run_config or run_config_for(task, preset, duration_s, use_fast)
        if targets_m is not None:
            targets_m = np.asarray(targets_m, dtype=float)
            if not tasks.TASKS[task].course or tasks.TASKS[task].moving:
                raise EnvError("targets_m is a course: it needs the waypoints task")
            run_config = dataclasses.replace(run_config, task=dataclasses.replace(
                run_config.task, targets_m=tuple(map(tuple, targets_m))))
            run_config.validate()
        spread = run_config.task.start_spread_m_s if start_spread_m_s is None else start_spread_m_s
        if not (isinstance(spread, (int, float)) and math.isfinite(spread) and spread >= 0):
            raise EnvError(f"start_spread_m_s must be a number >= 0 (m/s), got {spread!r}")
        self._arguments = dict(num_envs=num_envs, task=task, targets_m=targets_m,
                               nthread=nthread, run_config=run_config, render_mode=render_mode,
                               width=width, height=height, max_episode_steps=max_episode_steps,
                               start_spread_m_s=start_spread_m_s,
                               autoreset_mode=autoreset_mode)
        """What rebuilds this env (pickling, deep copies)."""
        self.run_config = run_config
        self.task = tasks.TASKS[task]
        """The task: its observation, reward, termination and episode start."""
        self.fixed_course = targets_m
        self.start_spread_m_s = float(spread)
        self.max_episode_steps = max_episode_steps
        rc = self.run_config
        nthread = nthread or min(os.cpu_count() or 1, num_envs)
        butterfly, self.curve = factory.build(rc)
        self.flights = factory.flights_of(rc, butterfly, self.curve, nthread=nthread)
        course_ = rc.task.course if rc.task.flies_course else None
        self.ntarget = len(course_.targets_m) if course_ is not None else 0
        self.moving = self.task.moving
        """Whether the course is one moving target's path (follow)."""
        self.interval_s = course_.interval_s if course_ is not None else 0.0
        cfg = drive.external(drive.plugin_config(
            butterfly, self.curve, rc.flight, None, fitness_name=rc.optimize.fitness,
            cruise=rc.cruise, course_=course_), rc.controller)
        self.butterfly = drive.with_drive(butterfly, cfg)
        self.model = self.butterfly.model
        self._state = drive.state_slice(self.model)
        self.num_envs = num_envs
        self.sim = mjbatch.Batch(self.model, nsim=num_envs, nthread=nthread)
        self.control_steps = self.flights.control_steps
        self.dt = self.control_steps * rc.flight.dt_s
        """An env step's flight time, s (the control period)."""
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        self.inputs = [signals.INPUTS[name] for name in self.task.inputs]
        self._set_spaces(num_envs)
        self._set_columns()
        self._plugin = self.sim.bind("plugin_state")
        self._warnings = self.sim.warning[:, :, 1]  # each simulation's warning counts
        self._warned, self._warned_total = np.zeros(num_envs, dtype=int), 0
        """The counts after the last step (_advance reads the new warnings off them)."""
        self._qpos, self._qvel = self.sim.bind("qpos"), self.sim.bind("qvel")
        self._time = self.sim.bind("time")
        self._done = np.zeros(num_envs, dtype=bool)
        self._any_done = False
        self._elapsed = np.zeros(num_envs, dtype=int)
        every = np.ones(num_envs, dtype=bool)  # info's masks
        self._masks = {f"_{key}": every for key in INFO_KEYS + tuple(
            f"reward_{name}" for name in self.task.reward_names)
            if key != "points_passed" or (self.ntarget and not self.moving)}
        self._going_on = {"reason": np.array(REASONS)[np.zeros(num_envs, dtype=int)],
                          "numerical_failure": np.zeros(num_envs, dtype=bool),
                          "is_success": np.zeros(num_envs, dtype=bool)}
        """info's end of every butterfly while none ended."""
        self._time_limit = self.run_config.flight.duration_s - TIME_ROUNDING_S
        self._ends = np.zeros(max(drive.Status) + 1, dtype=bool)
        self._status_reason = np.zeros(max(drive.Status) + 1, dtype=int)
        for status, (reason, _) in drive.STATUS_REASONS.items():
            self._ends[status] = self.task.terminates(reason)
            self._status_reason[status] = REASONS.index(reason) if self._ends[status] else 0
        self._success = REASONS.index(self.task.success)
        self._reasons = np.array(REASONS)
        self.render_mode, self._size = render_mode, (width, height)
        self._frames: Frames | None = None
        self._render_data: mujoco.MjData | None = None

    def _set_spaces(self, num_envs: int) -> None:
        """The action and observation spaces (papilio.drive maps the actions onto the
        commands' ranges)."""
        self.single_action_space = spaces.Box(-1.0, 1.0, (len(ACTIONS),), dtype=np.float32)
        bounds = np.array([[bound / item.scale for bound in OBSERVATION_BOUNDS.get(
            name, (-math.inf, math.inf))] for name, item in zip(self.task.inputs, self.inputs)])
        self.single_observation_space = spaces.Box(bounds[:, 0].astype(np.float32),
                                                   bounds[:, 1].astype(np.float32),
                                                   dtype=np.float32)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space,
                                                               num_envs)
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, num_envs)

    def _set_columns(self) -> None:
        """Where the env reads and writes each simulation's plugin_state (columns of
        the whole state): the drive's commands, its observation and bookkeeping."""
        base = self._state.start
        inputs = base + drive.OBSERVED.start + np.array(
            [drive.INPUT_NAMES.index(name) for name in self.task.inputs])
        self._columns = {
            "commands": slice(base + drive.WEIGHTS, base + drive.WEIGHTS + len(ACTIONS)),
            "inputs": inputs,
            "reward": slice(base + drive.REWARD.start,
                            base + drive.REWARD.start + 1 + len(self.task.reward_names)),
            "status": base + drive.STATUS, "next": base + drive.NEXT_TARGET}
        self._inverse_scale = np.array([1.0 / item.scale for item in self.inputs])

    # ------------------------------------------------------------------ state

    def _reached_columns(self) -> slice:
        """Where each simulation's course pass times lie in plugin_state."""
        start = self._state.start + drive.WEIGHTS + len(ACTIONS)
        return slice(start, start + self.ntarget)

    def _course_columns(self) -> slice:
        """Where each simulation's course points lie in plugin_state."""
        start = self._reached_columns().stop
        return slice(start, start + 3 * self.ntarget)

    def _points(self) -> np.ndarray:
        """(n, K, 3) each butterfly's course, m."""
        return self._plugin[:, self._course_columns()].reshape(-1, self.ntarget, 3)

    def _start(self, ids: np.ndarray, options: dict | None = None) -> None:
        """Reset simulations ids to the task's episode start, with options' course
        and start state (reset(options=...)) in place of its draws."""
        start = self.task.episode_start(self.np_random, len(ids), self.ntarget,
                                        self.fixed_course, flight=self.run_config.flight,
                                        spread_m_s=self.start_spread_m_s,
                                        shape=self.run_config.task.course_shape)
        given = checked_reset_options(options or {}, len(ids), self.num_envs,
                                      self.ntarget, self.task.name, self.model)
        points = given.get("targets_m", start.points_m)
        velocity = given.get("velocity_m_s", start.velocity_m_s)
        self.sim.reset(ids=ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._warned[ids] = self._warnings[ids].sum(axis=1)  # cleared
        self._warned_total = self._warned.sum()
        self._qpos[ids] = given.get("qpos", self.flights.initial_qpos())
        self._qvel[ids] = given["qvel"] if "qvel" in given else self.flights.start_qvel(
            len(ids), velocity)
        if points is not None:
            self._plugin[ids, self._course_columns()] = points.reshape(len(ids), -1)
        self.sim.forward(ids=ids)
        self._done[ids] = False
        self._any_done = bool(self._done.any())
        self._elapsed[ids] = 0

    def _observe(self) -> np.ndarray:
        """(n, k) float32 the task's inputs of the butterflies at the end of the latest
        control period, each over its scale: the drive's (papilio.drive.OBSERVED), as
        its network would see them."""
        return (self._plugin[:, self._columns["inputs"]] * self._inverse_scale).astype(
            np.float32)

    def _info(self, reason: np.ndarray | None, terms: dict[str, np.ndarray]
              ) -> dict[str, np.ndarray]:
        """info of every butterfly (reason: REASONS' indices; None: no episode ended):
        (n,) arrays, each with its all-true _key mask."""
        if reason is None:  # arrays that the env never writes to
            info = dict(self._going_on)
        else:
            info = {"reason": self._reasons[reason],
                    "numerical_failure": reason == REASONS.index(NUMERICAL),
                    "is_success": reason == self._success}
        if self.ntarget and not self.moving:
            info["points_passed"] = self._plugin[:, self._columns["next"]].astype(int)
        for name, value in terms.items():
            info[f"reward_{name}"] = value
        info.update(self._masks)
        return info

    def _open(self) -> None:
        if self.closed:
            raise EnvError("the env is closed: make a new one")

    # ------------------------------------------------------------------ API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start every butterfly's episode (options: RESET_OPTIONS, for this one)."""
        self._open()
        super().reset(seed=seed)
        with quiet_mujoco():
            self._start(np.arange(self.num_envs), options)
        terms = {name: np.zeros(self.num_envs) for name in self.task.reward_names}
        return self._observe(), self._info(np.zeros(self.num_envs, dtype=int), terms)

    @engine_timer.untimed
    def step(self, actions):
        """Step every butterfly one control period with actions (num_envs, 6)."""
        self._open()
        result = self._step(checked_actions(actions, (self.num_envs, len(ACTIONS))))
        return self._restart_ended(*result) if self._same_step else result

    def _step(self, actions: np.ndarray):
        """step() of checked actions (num_envs, 6)."""
        restarting = self._done.copy() if self._any_done else None
        failed = self._advance(actions, restarting)
        self._elapsed += 1 if restarting is None else ~restarting
        observation = self._observe()
        bad = failed
        if not np.isfinite(observation).all():  # a state no longer finite
            bad = ~np.isfinite(observation).all(axis=1) | (False if bad is None else bad)
        # the drive's reward of the period (papilio.tasks.task's, csrc/drive/reward.c)
        rewards = self._plugin[:, self._columns["reward"]].T.copy()  # reward, its terms
        reward, terms = rewards[0], dict(zip(self.task.reward_names, rewards[1:]))
        if restarting is not None or bad is not None:  # they earn nothing this step
            counted = ~restarting if bad is None else ~bad if restarting is None else (
                ~bad & ~restarting)
            reward = np.where(counted, reward, 0.0)
            terms = {name: np.where(counted, value, 0.0) for name, value in terms.items()}
            if bad is not None:
                observation[bad] = 0.0
        terminated, truncated, reason = self._ending(bad, restarting)
        self._done = terminated | truncated
        self._any_done = reason is not None
        return observation, reward, terminated, truncated, self._info(reason, terms)

    def _restart_ended(self, observation, reward, terminated, truncated, info):
        """SAME_STEP: restart the butterflies whose episode the step ended, giving their
        new episodes' first observation and info, the ended ones' as final_obs and
        final_info."""
        ended = terminated | truncated
        if not self._any_done:
            return observation, reward, terminated, truncated, info
        ids = np.flatnonzero(ended)
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in ids:
            final_obs[i] = observation[i].copy()
        final_info = {key: value for key, value in info.items() if key[0] != "_"}
        final_info.update({f"_{key}": ended for key in list(final_info)})
        with quiet_mujoco():
            self._start(ids)
        observation[ids] = self._observe()[ids]
        terms = {name: np.where(ended, 0.0, info[f"reward_{name}"])
                 for name in self.task.reward_names}
        info = {**self._info(None, terms), "final_obs": final_obs, "_final_obs": ended,
                "final_info": final_info, "_final_info": ended}
        return observation, reward, terminated, truncated, info

    def _advance(self, actions: np.ndarray, restarting: np.ndarray | None) -> np.ndarray | None:
        """Restart the ended butterflies (restarting; None: none) and step the others
        one control period with actions; (n,) whether each failed (a MuJoCo error or
        warning), None where none did."""
        failed = None
        with quiet_mujoco():
            stepping = None
            if restarting is not None:
                self._start(np.flatnonzero(restarting))
                stepping = np.flatnonzero(~restarting)
            self._plugin[:, self._columns["commands"]] = actions  # the drive maps them
            try:  # the restarted ones only reset (gymnasium's next-step autoreset)
                if stepping is None or len(stepping):
                    self.sim.rollout(self.control_steps, record=(), ids=stepping)
            except mjbatch.SimulationError as error:  # they kept their state: a numerical end
                failed = np.zeros(self.num_envs, dtype=bool)
                failed[np.asarray(error.ids, dtype=int)] = True
        total = self._warnings.sum()
        if total == self._warned_total and failed is None:
            return None
        # a warned one stopped stepping there (a restart clears its counts)
        counts = self._warnings.sum(axis=1)
        warned = counts > self._warned
        self._warned, self._warned_total = counts, total
        if failed is None:
            return warned if warned.any() else None
        return failed | warned

    def _ending(self, bad: np.ndarray | None, restarting: np.ndarray | None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(terminated, truncated, reason) of each butterfly after a step: the task's
        ends, a failed step or a state no longer finite (bad; None: none), the flight
        time, max_episode_steps; reason indexes REASONS (None: no episode ended). A
        restarted one goes on."""
        status = self._plugin[:, self._columns["status"]].astype(np.intp)
        terminated = self._ends[status]
        if bad is not None:
            terminated |= bad
        timed_out = self._time >= self._time_limit
        truncated = timed_out if self.max_episode_steps is None else (
            timed_out | (self._elapsed >= self.max_episode_steps))
        if restarting is not None:
            terminated &= ~restarting
            truncated &= ~restarting
        if not (terminated.any() or truncated.any()):
            return terminated, truncated, None
        truncated &= ~terminated
        reason = np.zeros(self.num_envs, dtype=int)
        numerical = np.zeros(self.num_envs, dtype=bool) if bad is None else bad
        reason[terminated] = np.where(numerical, REASONS.index(NUMERICAL),
                                      self._status_reason[status])[terminated]
        reason[truncated] = np.where(timed_out, REASONS.index(TIME),
                                     REASONS.index(STEP_LIMIT))[truncated]
        return terminated, truncated, reason

    def render(self) -> tuple[np.ndarray, ...] | None:
        """With render_mode 'rgb_array', one frame per butterfly (render_frame's)."""
        if self.render_mode != "rgb_array":
            return None
        self._open()
        return tuple(self.render_frame(i) for i in range(self.num_envs))

    def render_frame(self, index: int = 0, width: int | None = None, height: int | None = None,
                     ) -> np.ndarray:
        """(height, width, 3) uint8: butterfly index and its course seen by MuJoCo's
        renderer, from a camera following it (the env's size unless given)."""
        self._open()
        size = (width or self._size[0], height or self._size[1])
        if self._frames is None or (self._frames.width, self._frames.height) != size:
            if self._frames is not None:
                self._frames.close()
            self._frames = Frames(self.model, *size)
        data = self.scene_data(index)
        camera = mujoco.MjvCamera()
        camera.lookat[:] = data.xpos[self.butterfly.body_id]
        camera.distance, camera.azimuth, camera.elevation = 0.4, 150.0, -20.0
        return self._frames.render(data, camera, lambda scene: self.draw_course(scene, index))

    def scene_data(self, index: int, data: mujoco.MjData | None = None) -> mujoco.MjData:
        """Butterfly index's state in an MjData (a kept one unless data), its
        positions computed for drawing."""
        if data is None:
            self._render_data = self._render_data or mujoco.MjData(self.model)
            data = self._render_data
        self.sim.get_data(index, data)
        with quiet_mujoco():
            mujoco.mj_forward(self.model, data)
        return data

    def draw_course(self, scene: mujoco.MjvScene, index: int) -> None:
        """Add butterfly index's course (add_course) to scene, where it flies one."""
        if not self.ntarget:
            return
        state = self._plugin[index, self._state]
        points = self._points()[index]
        if self.moving:  # the target where it is now
            points = course.target_at(points[None], self.interval_s,
                                      np.array([[self._time[index]]]))[0]
        add_course(scene, state[drive.COM0], points + state[drive.COM0],
                   0 if self.moving else int(state[drive.NEXT_TARGET]))

    def close_extras(self, **kwargs) -> None:
        """Free the Batch and the renderer (gymnasium's close() calls this once)."""
        if self._frames is not None:
            self._frames.close()
        self._frames = self._render_data = None
        self.sim = self._plugin = self._qpos = self._qvel = self._time = self._warnings = None

    def __getstate__(self) -> dict:
        """The arguments that rebuild the env, and its simulations' state."""
        state = None if self.closed else {
            "rows": self.sim.state.copy(), "warning": self.sim.warning.copy(),
            "done": self._done.copy(), "elapsed": self._elapsed.copy()}
        return {"arguments": self._arguments, "state": state, "np_random": self._np_random,
                "np_random_seed": self._np_random_seed, "spec": getattr(self, "spec", None)}

    def __setstate__(self, saved: dict) -> None:
        self.__init__(**saved["arguments"])
        self._np_random, self._np_random_seed = saved["np_random"], saved["np_random_seed"]
        if saved["spec"] is not None:
            self.spec = saved["spec"]
        state = saved["state"]
        if state is None:
            self.close()
            return
        self.sim.state[:] = state["rows"]
        self.sim.warning[:] = state["warning"]
        self._done[:], self._elapsed[:] = state["done"], state["elapsed"]
        self._any_done = bool(self._done.any())
