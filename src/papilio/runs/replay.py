"""Recorded flights read back from run folders, for renderers and exporters.

A run folder (from ``papilio fly`` or ``papilio optimize``) holds the config it
ran and the sampled state vector of its flight; with them the butterfly's
full pose (every body's position and orientation) can be recomputed at any
sample by MuJoCo's kinematics.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import zipfile
import zlib

import mujoco
import numpy as np

from papilio import files
from papilio.config import schema as config
from papilio.flight import course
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
    target_interval_s: float = 0.0
    """> 0: targets_m is one moving target's path, a point every target_interval_s
    (the follow task; papilio.flight.course.Course.moving)."""

    def target_track(self, times_s: np.ndarray) -> np.ndarray:
        """(T, 3) world positions of the moving target at times_s, m."""
        times = np.asarray(times_s, dtype=float)[None]
        return course.target_at(self.targets_m[None], self.target_interval_s, times)[0]

    def shown_targets(self, time_s: float) -> np.ndarray:
        """(K, 3) the course's points, or (1, 3) where a moving target is at time_s, m."""
        if self.target_interval_s > 0:
            return self.target_track(np.array([time_s]))
        return self.targets_m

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


MAX_ARRAY_BYTES = 2 << 30
"""Largest array of a trajectory.npz a replay reads, bytes (2 GiB: 17 million samples
of the paper's state vector)."""


def read_arrays(path: pathlib.Path, shapes: dict[str, tuple[int | None, ...]],
                max_samples: int, error: type[Exception] = ValueError
                ) -> dict[str, np.ndarray]:
    """Float arrays of a trajectory.npz, each checked before it is read.

    shapes gives each array's shape, None standing for the samples, which every
    array that has them shares and of which there are at most max_samples. A
    member's header is read first, so no array larger than its shape allows (nor
    than MAX_ARRAY_BYTES) is decompressed. Raises error naming the file and what
    is wrong with it.
    """
    arrays: dict[str, np.ndarray] = {}
    samples = None
    with files.open_regular(path, "the trajectory", error) as file:
        try:
            with zipfile.ZipFile(file) as archive:
                for name, shape in shapes.items():
                    arrays[name] = _read_array(archive, path, name, shape, max_samples, error)
                    if None in shape:
                        rows = arrays[name].shape[shape.index(None)]
                        if samples not in (None, rows):
                            raise error(f"{path}: {name} has {rows} samples, the arrays before"
                                        f" it {samples}")
                        samples = rows
        except error:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as failure:
            raise error(f"{path} is truncated or corrupt ({' '.join(str(failure).split())}):"
                        " run the flight again") from None
    return arrays


def _read_array(archive: zipfile.ZipFile, path: pathlib.Path, name: str,
                shape: tuple[int | None, ...], max_samples: int, error: type[Exception]
                ) -> np.ndarray:
    try:
        info = archive.getinfo(f"{name}.npy")
    except KeyError:
        raise error(f"{path} has no {name} array (an older or foreign file): run the flight"
                    " again") from None
    with archive.open(info) as member:
        version = np.lib.format.read_magic(member)
        if version not in ((1, 0), (2, 0)):
            raise error(f"{path}: {name} is in .npy format {version}, not 1.0 or 2.0")
        read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                       else np.lib.format.read_array_header_2_0)
        found, fortran_order, dtype = read_header(member)
        wanted = "(" + ", ".join("samples" if n is None else str(n) for n in shape) + ")"
        if (dtype != np.dtype("<f8") or fortran_order or len(found) != len(shape)
                or any(n is not None and n != m for n, m in zip(shape, found))):
            raise error(f"{path}: {name} holds {dtype} of shape {found}; the run's model needs"
                        f" float64 of shape {wanted}")
        rows = found[shape.index(None)] if None in shape else 0
        nbytes = 8 * math.prod(found)
        if rows > max_samples or nbytes > MAX_ARRAY_BYTES:
            raise error(f"{path}: {name} has {rows:,} samples ({nbytes / 1e9:.3g} GB); the run's"
                        f" config records at most {max_samples:,} and a replay reads at most"
                        f" {MAX_ARRAY_BYTES / 1e9:.3g} GB: record the flight with a larger"
                        " flight.record_dt_s")
        data = member.read(nbytes)
    if len(data) != nbytes:
        raise error(f"{path}: {name} is cut short: run the flight again")
    return np.frombuffer(data, dtype="<f8").reshape(found)


def load(run_dir: str | pathlib.Path) -> Flight:
    """The flight of a run folder; raises ReplayError naming what is missing or broken."""
    run_dir = pathlib.Path(run_dir)
    config_path = run_dir / runs.CONFIG
    trajectory_path = run_dir / runs.TRAJECTORY
    if not run_dir.is_dir():
        raise ReplayError(f"{files.shown(run_dir)} is not a folder: give a papilio fly or"
                          " optimize run folder")
    for path in (config_path, trajectory_path):
        if not path.exists():
            raise ReplayError(f"{path} is missing: {run_dir} is not a finished run folder")
    try:
        run_config = config.load(config_path)
    except config.ConfigError as error:
        raise ReplayError(str(error)) from None
    butterfly = model.build(run_config.butterfly, run_config.aero, run_config.servo,
                            timestep_s=run_config.flight.dt_s, with_plugin=False,
                            look=run_config.look)
    arrays = read_arrays(trajectory_path, {"time_s": (None,),
                                           "qpos": (None, butterfly.model.nq)},
                         run_config.flight.nsample, ReplayError)
    time_s, qpos = arrays["time_s"], arrays["qpos"]
    valid = np.flatnonzero(np.isfinite(qpos).all(axis=1))
    if len(valid) < 2:
        raise ReplayError(f"{trajectory_path} has fewer than two valid samples")
    last = valid[-1] + 1
    if not (np.all(np.isfinite(time_s[:last])) and np.all(np.diff(time_s[:last]) > 0)):
        raise ReplayError(f"{trajectory_path}: time_s is not finite and increasing from sample"
                          " to sample")
    flight = Flight(run_dir=run_dir, butterfly=butterfly, time_s=time_s[:last], qpos=qpos[:last])
    if not run_config.task.flies_course:
        return flight
    start = flight.com_track(np.zeros(1))[0]
    course_ = run_config.task.course
    points = course_.points
    if course_.moving:  # a moving target: its path, no pass times
        return dataclasses.replace(flight, targets_m=start + points,
                                   target_radius_m=course_.radius_m,
                                   target_interval_s=course_.interval_s)
    reached = None
    try:
        summary = files.read_json(run_dir / runs.SUMMARY, files.TEXT_BYTES, "the summary",
                                  ReplayError)
        figures = summary.get("course") or summary.get("best_course") or {}  # fly, optimize
        reached = np.array([np.nan if t is None else t for t in figures["reached_s"]],
                           dtype=float)
        if reached.shape != (len(points),):
            reached = None
    except (ReplayError, AttributeError, KeyError, TypeError, ValueError, OverflowError):
        pass  # no pass times: the points are drawn as not passed
    return dataclasses.replace(flight, targets_m=start + points,
                               target_radius_m=run_config.task.radius_m, reached_s=reached)
