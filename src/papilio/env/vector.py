"""ButterflyVectorEnv: many butterflies in one mujoco.batch.Batch behind the vector env API."""

from __future__ import annotations

import dataclasses
import math
import os

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces
from mujoco import batch as mjbatch

from papilio.compiled import drive
from papilio.config import factory
from papilio.config import schema as config
from papilio.control import signals
from papilio.env.rendering import Frames, add_course, quiet_mujoco
from papilio.env.spec import (ACTIONS, DEFAULT_DURATION_S, ENVS,
                              OBSERVATION_BOUNDS, REASONS, STEP_LIMIT,
                              TIME_ROUNDING_S, EnvError, checked_actions,
                              checked_reset_options, run_config_for)
from papilio.flight import course, observation
from papilio.flight.params import NUMERICAL, TIME
from papilio.physics import engine_timer
from papilio.tasks import registry as tasks
from papilio.tasks.task import Snapshot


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
    Observations are float32 (n, k), rewards float64 (n,), as the module says;
    autoreset is gymnasium's next-step mode: the step after an episode ends
    resets it and returns its first observation (reward 0).
    """

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP,
                "render_modes": ["rgb_array"], "render_fps": 1000}

    def __init__(self, num_envs: int = 1, task: str = "waypoints", preset: str = "swallowtail",
                 duration_s: float = DEFAULT_DURATION_S, use_fast: bool = True,
                 targets_m=None, nthread: int = 0, run_config: config.RunConfig | None = None,
                 render_mode: str | None = None, width: int = 480, height: int = 360,
                 max_episode_steps: int | None = None, start_spread_m_s: float | None = None):
        self._check_arguments(num_envs, task, render_mode, max_episode_steps)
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
                               start_spread_m_s=start_spread_m_s)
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
        self.score = self.task.make_fitness(rc.flight, rc.cruise, rc.butterfly.total_mass_kg,
                                            course_)
        """The task's fitness, whose terms its rewards use."""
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
        self._plugin = self.sim.bind("plugin_state")
        self._qpos, self._qvel = self.sim.bind("qpos"), self.sim.bind("qvel")
        self._time = self.sim.bind("time")
        self._rows = np.arange(num_envs)
        self._done = np.zeros(num_envs, dtype=bool)
        self._elapsed = np.zeros(num_envs, dtype=int)
        self._ends = np.zeros(max(drive.Status) + 1, dtype=bool)
        self._status_reason = np.zeros(max(drive.Status) + 1, dtype=int)
        for status, (reason, _) in drive.STATUS_REASONS.items():
            self._ends[status] = self.task.terminates(reason)
            self._status_reason[status] = REASONS.index(reason) if self._ends[status] else 0
        self._success = REASONS.index(self.task.success)
        self._reasons = np.array(REASONS)
        self._progress = np.zeros(num_envs)
        self._legs = np.zeros((num_envs, max(self.ntarget, 1)))
        self.render_mode, self._size = render_mode, (width, height)
        self._frames: Frames | None = None
        self._render_data: mujoco.MjData | None = None

    def _check_arguments(self, num_envs, task, render_mode, max_episode_steps) -> None:
        """Raise EnvError naming the first argument that the env cannot take."""
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise EnvError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if task not in ENVS.values():
            raise EnvError(f"unknown task {task!r}; the environments fly:"
                           f" {', '.join(ENVS.values())}")
        if render_mode not in self.metadata["render_modes"] + [None]:
            raise EnvError(f"the vector env's render_mode must be None or 'rgb_array',"
                           f" got {render_mode!r}")
        if max_episode_steps is not None and not (
                isinstance(max_episode_steps, int) and max_episode_steps >= 1):
            raise EnvError(f"max_episode_steps must be an integer >= 1 or None,"
                           f" got {max_episode_steps!r}")

    def _set_spaces(self, num_envs: int) -> None:
        """The action's ranges (low, nominal, high of each command) and the spaces."""
        rc = self.run_config
        low, high = rc.butterfly.feather_range_rad
        ranges = [(low, 0.0, high)] * 2 + [(rc.controller.flap_offset_range_rad[0], 0.0,
                                            rc.controller.flap_offset_range_rad[1])] * 2 + [
            (rc.controller.flap_amplitude_range[0], 1.0, rc.controller.flap_amplitude_range[1])
        ] * 2
        self._low, self._nominal, self._high = (np.array(c) for c in zip(*ranges))
        self._up, self._down = self._high - self._nominal, self._nominal - self._low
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

    def _snapshot(self, ids: np.ndarray | None = None) -> Snapshot:
        """The butterflies ids (None: all) now, as the task reads them (copies)."""
        rows = slice(None) if ids is None else ids
        state = self._plugin[rows, self._state]
        course_ = {}
        if self.ntarget:
            course_ = {"passed": state[:, drive.NEXT_TARGET].astype(int),
                       "points_m": self._points()[rows].copy(), "legs_m": self._legs[rows].copy(),
                       "reached_s": self._plugin[rows, self._reached_columns()].copy()}
        return Snapshot(self.flights, np.array(self._qpos[rows]), np.array(self._qvel[rows]),
                        com0_m=state[:, drive.COM0].copy(),
                        score_sum=state[:, drive.SCORE].copy(), **course_)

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
        self._qpos[ids] = given.get("qpos", self.flights.initial_qpos())
        self._qvel[ids] = given["qvel"] if "qvel" in given else self.flights.start_qvel(
            len(ids), velocity)
        if points is not None:
            self._plugin[ids, self._course_columns()] = points.reshape(len(ids), -1)
            self._legs[ids] = course.legs(points)
        self.sim.forward(ids=ids)
        self._done[ids] = False
        self._elapsed[ids] = 0
        self._progress[ids] = self.task.progress(self._snapshot(ids))

    def _course_progress(self) -> np.ndarray:
        """(n,) each flight's progress as the task counts it (waypoints: k + (1 - d / l),
        K once all K points are passed)."""
        return self.task.progress(self._snapshot())

    def _observe(self, now: Snapshot | None = None) -> np.ndarray:
        """(n, k) float64 the task's inputs of the butterflies now (a Snapshot of them;
        None: taken here)."""
        now = now or self._snapshot()
        target = None
        if self.moving:
            target = course.target_at(now.points_m, self.interval_s, self._time[:, None])[:, 0]
        elif self.ntarget:
            target = now.points_m[self._rows, np.minimum(now.passed, self.ntarget - 1)]
        seen = observation.observe(
            # each env keeps its own time; the network's inputs do not read time_s
            self.butterfly, now.qpos, time_s=math.nan, flights=self._rows,
            altitude_m=now.com_m[:, 2] - now.com0_m[:, 2],
            flap_state=self.curve.state(self._time), qvel=now.qvel,
            velocity_xz=now.velocity_xz, com_m=now.com_m - now.com0_m, target_m=target)
        return signals.input_signal(seen, self.inputs)

    def _commands(self, action: np.ndarray) -> np.ndarray:
        """The drive's commands of actions in [-1, 1] (n, 6): rad, rad, factor."""
        return self._nominal + action * np.where(action >= 0, self._up, self._down)

    def _info(self, reason: np.ndarray, terms: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """info of every butterfly: (n,) arrays, each with its all-true _key mask."""
        info = {"reason": self._reasons[reason], "numerical_failure": reason == REASONS.index(
            NUMERICAL), "is_success": reason == self._success}
        if self.ntarget and not self.moving:
            info["points_passed"] = self._plugin[:, self._state.start + drive.NEXT_TARGET
                                                 ].astype(int)
        info.update({f"reward_{name}": value for name, value in terms.items()})
        every = np.ones(self.num_envs, dtype=bool)
        info.update({f"_{key}": every for key in list(info)})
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
        zero = np.zeros(self.num_envs)
        terms = {name: zero.copy() for name in self.task.reward_terms(
            self.score, zero, zero, self._snapshot())}
        return (self._observe().astype(np.float32),
                self._info(np.zeros(self.num_envs, dtype=int), terms))

    @engine_timer.untimed
    def step(self, actions):
        """Step every butterfly one control period with actions (num_envs, 6)."""
        self._open()
        return self._step(checked_actions(actions, (self.num_envs, len(ACTIONS))))

    def _step(self, actions: np.ndarray):
        """step() of checked actions (num_envs, 6) in [-1, 1]."""
        restarting = self._done.copy()
        failed = self._advance(actions, restarting)
        self._elapsed += ~restarting
        finite = (np.isfinite(self._qpos).all(axis=1) & np.isfinite(self._qvel).all(axis=1)
                  & ~failed)
        now = self._snapshot()
        progress = self.task.progress(now)
        terms = self.task.reward_terms(self.score, self._progress, progress, now)
        reward = self.task.combine(terms)
        self._progress = progress
        counted = finite & ~restarting  # a failed step and a restart earn nothing
        reward = np.where(counted, reward, 0.0)
        terms = {name: np.where(counted, value, 0.0) for name, value in terms.items()}
        terminated, truncated, reason = self._ending(finite, restarting)
        self._done = terminated | truncated
        observation = np.where(finite[:, None], self._observe(now), 0.0).astype(np.float32)
        return observation, reward, terminated, truncated, self._info(reason, terms)

    def _advance(self, actions: np.ndarray, restarting: np.ndarray) -> np.ndarray:
        """Restart the ended butterflies (restarting) and step the others one control
        period with actions; (n,) whether each failed (a MuJoCo error or warning)."""
        restart = np.flatnonzero(restarting)
        failed = np.zeros(self.num_envs, dtype=bool)
        warnings = self.sim.warning[:, :, 1]
        with quiet_mujoco():
            if len(restart):
                self._start(restart)
            start = self._state.start + drive.WEIGHTS
            self._plugin[:, start:start + len(ACTIONS)] = self._commands(actions)
            stepping = np.flatnonzero(~restarting) if len(restart) else None
            seen = warnings.sum(axis=1)
            try:  # the restarted ones only reset (gymnasium's next-step autoreset)
                if stepping is None or len(stepping):
                    self.sim.rollout(self.control_steps, record=(), ids=stepping)
            except mjbatch.SimulationError as error:  # they kept their state: a numerical end
                failed[np.asarray(error.ids, dtype=int)] = True
        return failed | (warnings.sum(axis=1) > seen)  # a warned one stopped stepping there

    def _ending(self, finite: np.ndarray, restarting: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(terminated, truncated, reason) of each butterfly after a step: the task's
        ends, a state no longer finite, the flight time, max_episode_steps;
        reason indexes REASONS. A restarted one goes on."""
        status = self._plugin[:, self._state.start + drive.STATUS].astype(int)
        terminated = (self._ends[status] | ~finite) & ~restarting
        timed_out = self._time >= self.run_config.flight.duration_s - TIME_ROUNDING_S
        truncated = timed_out & ~terminated & ~restarting
        reason = np.zeros(self.num_envs, dtype=int)
        if terminated.any():
            reason[terminated] = np.where(finite, self._status_reason[status],
                                          REASONS.index(NUMERICAL))[terminated]
        reason[truncated] = REASONS.index(TIME)
        if self.max_episode_steps is not None:
            limited = (self._elapsed >= self.max_episode_steps) & ~terminated & ~truncated
            limited &= ~restarting
            truncated |= limited
            reason[limited] = REASONS.index(STEP_LIMIT)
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
        self.sim = self._plugin = self._qpos = self._qvel = self._time = None

    def __getstate__(self) -> dict:
        """The arguments that rebuild the env, and its simulations' state."""
        state = None if self.closed else {
            "rows": self.sim.state.copy(), "warning": self.sim.warning.copy(),
            "done": self._done.copy(), "elapsed": self._elapsed.copy(),
            "progress": self._progress.copy(), "legs": self._legs.copy()}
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
        self._progress[:], self._legs[:] = state["progress"], state["legs"]
