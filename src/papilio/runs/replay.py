"""Recorded flights read back from run folders, for renderers and exporters.

A run folder (from ``papilio fly`` or ``papilio optimize``) holds the config it
ran and the sampled state vector of its flight; with them the butterfly's
full pose (every body's position and orientation) can be recomputed at any
sample by MuJoCo's kinematics.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import zipfile

import mujoco
import numpy as np

from papilio.config import schema as config
from papilio.physics import model
from papilio.runs import folders as runs


class ReplayError(ValueError):
    """A run folder cannot be replayed; the message says which file and why."""


@dataclasses.dataclass(frozen=True)
class Flight:
    """One recorded flight and the model it flew (without aerodynamics: not needed)."""

    run_dir: pathlib.Path
    butterfly: model.ButterflyModel
    time_s: np.ndarray
    """(S,) sample times, s, up to the flight's last sample."""
    qpos: np.ndarray
    """(S, nq) state vectors at those times."""
    targets_m: np.ndarray | None = None
    """(K, 3) world positions of the course's points (the run's task.targets_m
    from the start's centre of mass), m; None without a course."""
    target_radius_m: float = 0.0
    """How close the flight had to come to pass a point, m."""
    reached_s: np.ndarray | None = None
    """(K,) when the flight passed each point, s (NaN: not; summary.json's course)."""

    @staticmethod
    def offset(index: int, spacing_m: float) -> np.ndarray:
        """The world shift of the index-th of several flights shown together, (3,) m:
        each one spacing_m further to the right (-y) than the one before."""
        return np.array([0.0, -index * spacing_m, 0.0])

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1])

    @property
    def shown_reached_s(self) -> np.ndarray | None:
        """(K,) when a replay shows each point passed, s: its pass time, or the
        last sample's where the pass falls after it (a flight ends on the step
        it passes its last point, between samples); NaN: not passed."""
        if self.reached_s is None:
            return None
        return np.minimum(self.reached_s, self.duration_s)  # NaN stays NaN

    def sample(self, time_s: float) -> np.ndarray:
        """qpos at the sample nearest to time_s (clamped to the flight), (nq,)."""
        index = int(np.clip(np.rint(time_s / (self.time_s[1] - self.time_s[0])), 0,
                            len(self.time_s) - 1))
        return self.qpos[index]

    def poses(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position (T, nbody, 3) and orientation (T, nbody, 4), w x y z, of
        every body at the samples nearest to times_s."""
        pos, quat, _ = self._kinematics(times_s)
        return pos, quat

    def com_track(self, times_s: np.ndarray) -> np.ndarray:
        """World centre of mass of the body at the samples nearest to times_s, (T, 3)."""
        return self._kinematics(times_s)[2][:, self.butterfly.model.body(model.BODY).id]

    def _kinematics(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """xpos, xquat and xipos of every body at the samples nearest to times_s."""
        m = self.butterfly.model
        data = mujoco.MjData(m)
        pos = np.zeros((len(times_s), m.nbody, 3))
        quat = np.zeros((len(times_s), m.nbody, 4))
        com = np.zeros((len(times_s), m.nbody, 3))
        for i, t in enumerate(times_s):
            data.qpos[:] = self.sample(t)
            mujoco.mj_kinematics(m, data)
            pos[i], quat[i], com[i] = data.xpos, data.xquat, data.xipos
        return pos, quat, com


def load(run_dir: str | pathlib.Path) -> Flight:
    """The flight of a run folder; raises ReplayError naming what is missing or broken."""
    run_dir = pathlib.Path(run_dir)
    config_path = run_dir / runs.CONFIG
    trajectory_path = run_dir / runs.TRAJECTORY
    if not run_dir.is_dir():
        raise ReplayError(f"{run_dir} is not a folder: give a papilio fly or optimize run folder")
    for path in (config_path, trajectory_path):
        if not path.exists():
            raise ReplayError(f"{path} is missing: {run_dir} is not a finished run folder")
    try:
        run_config = config.load(config_path)
    except config.ConfigError as error:
        raise ReplayError(str(error)) from None
    try:
        with np.load(trajectory_path) as arrays:
            names = set(arrays.files)
            time_s = arrays["time_s"] if "time_s" in names else None
            qpos = arrays["qpos"] if "qpos" in names else None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        raise ReplayError(f"{trajectory_path} is truncated or corrupt ({error}):"
                          " run the flight again") from None
    if time_s is None or qpos is None:
        raise ReplayError(f"{trajectory_path} has no qpos/time_s arrays (an older or foreign"
                          " file): run the flight again")
    butterfly = model.build(run_config.butterfly, run_config.aero, run_config.servo,
                            timestep_s=run_config.flight.dt_s, with_plugin=False)
    if qpos.ndim != 2 or qpos.shape[1] != butterfly.model.nq:
        raise ReplayError(f"{trajectory_path}: qpos has shape {qpos.shape}, the model needs"
                          f" (samples, {butterfly.model.nq})")
    if time_s.shape != (len(qpos),):
        raise ReplayError(f"{trajectory_path}: {len(qpos)} qpos samples but time_s has shape"
                          f" {time_s.shape}")
    valid = np.flatnonzero(np.isfinite(qpos).all(axis=1))
    if len(valid) < 2:
        raise ReplayError(f"{trajectory_path} has fewer than two valid samples")
    last = valid[-1] + 1
    flight = Flight(run_dir=run_dir, butterfly=butterfly, time_s=time_s[:last], qpos=qpos[:last])
    if not run_config.task.flies_course:
        return flight
    start = flight.com_track(np.zeros(1))[0]
    reached = None
    try:
        summary = json.loads((run_dir / runs.SUMMARY).read_text())
        figures = summary.get("course") or summary.get("best_course") or {}  # fly, optimize
        reached = np.array([np.nan if t is None else t for t in figures["reached_s"]])
    except (OSError, ValueError, KeyError, TypeError):
        pass  # no pass times: the points are drawn as not passed
    return dataclasses.replace(flight, targets_m=start + run_config.task.course.points,
                               target_radius_m=run_config.task.radius_m, reached_s=reached)
