"""Drawing the butterflies: offscreen frames, the course's marks, MuJoCo's warnings kept quiet."""

from __future__ import annotations

import os
import sys
import threading

import mujoco
import numpy as np

from papilio.env.spec import EnvError

MARKER_M = 0.015
"""The radius of a course point's sphere in the frames, m (a mark, not the pass radius)."""
VIEWER_FPS = 60.0
"""How often the human viewer is given a new state, frames per second of wall time."""

_warning_lock = threading.Lock()
_quiet_depth = 0
_saved_warning = None


class _Quiet:
    """quiet_mujoco()'s block (a class, not a generator: the envs enter one every step)."""

    __slots__ = ()

    def __enter__(self) -> None:
        global _quiet_depth, _saved_warning
        with _warning_lock:
            if _quiet_depth == 0:
                _saved_warning = mujoco.get_mju_user_warning()
                mujoco.set_mju_user_warning(_ignore)
            _quiet_depth += 1

    def __exit__(self, *exception) -> None:
        global _quiet_depth, _saved_warning
        with _warning_lock:
            _quiet_depth -= 1
            if _quiet_depth == 0:
                mujoco.set_mju_user_warning(_saved_warning)
                _saved_warning = None


_QUIET = _Quiet()


def quiet_mujoco() -> _Quiet:
    """Inside the block, MuJoCo's warnings go nowhere (not to stdout, not to
    MUJOCO_LOG.TXT): the env reads the simulations' warning counters instead.
    MuJoCo's handler is the process's, so this holds for every thread while a
    block runs; a handler of the caller's comes back when the last block ends."""
    return _QUIET


def _ignore(message: str) -> None:
    """A MuJoCo warning handler that drops the message."""


def _gl_context(width: int, height: int):
    """An OpenGL context for offscreen frames: EGL or OSMesa where MUJOCO_GL names
    it now (papilio names EGL on a Linux machine without a display when it is
    imported, also after mujoco), else mujoco's default (GLFW, CGL, WGL)."""
    backend = os.environ.get("MUJOCO_GL", "").lower()
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            from mujoco.gl_context import GLContext
    except ImportError as error:
        raise EnvError(f"no OpenGL for rgb_array frames (MUJOCO_GL={backend!r}): {error}."
                       " On Linux without a display install EGL (scripts/os-packages gl)"
                       " and set MUJOCO_GL=egl") from None
    return GLContext(width, height)


def has_display() -> bool:
    """Whether MuJoCo's viewer can open a window here (Linux: DISPLAY or WAYLAND_DISPLAY)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def add_course(scene: mujoco.MjvScene, start_m: np.ndarray, points_m: np.ndarray,
               passed: int) -> None:
    """Append a course to scene, world frame, m: each point (K, 3) as a sphere of
    MARKER_M (those passed grey, the next one orange, the rest blue), and the legs
    from start_m (3,) through them as lines; what fits in the scene's free geoms."""
    identity = np.eye(3).ravel()
    colours = [(0.6, 0.6, 0.6, 0.8) if k < passed else
               (1.0, 0.5, 0.0, 1.0) if k == passed else (0.2, 0.4, 1.0, 0.8)
               for k in range(len(points_m))]
    for point, rgba in zip(points_m, colours):
        if scene.ngeom >= scene.maxgeom:
            return
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                            np.full(3, MARKER_M), point, identity,
                            np.array(rgba, dtype=np.float32))
        scene.ngeom += 1
    path = np.concatenate([start_m[None], points_m])
    for start, end in zip(path[:-1], path[1:]):
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), identity,
                            np.array((0.2, 0.4, 1.0, 0.8), dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, 2.0, start, end)
        scene.ngeom += 1


class Frames:
    """An offscreen renderer of a model at width x height: MuJoCo's scene and
    mjr_render in an OpenGL context of its own (_gl_context), rgb frames out."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int):
        if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
            raise EnvError(f"width and height must be pixels > 0, got {width!r}, {height!r}")
        # the offscreen buffer is the model's visual setting; only rendering reads it
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self.model, self.width, self.height = model, width, height
        self._context = _gl_context(width, height)
        self._context.make_current()
        self.scene = mujoco.MjvScene(model, maxgeom=10000)
        self._option, self._perturb = mujoco.MjvOption(), mujoco.MjvPerturb()
        self._mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self._rect = mujoco.MjrRect(0, 0, width, height)

    def render(self, data: mujoco.MjData, camera: mujoco.MjvCamera, draw=None) -> np.ndarray:
        """(height, width, 3) uint8: data seen from camera; draw(scene) adds geoms."""
        self._context.make_current()
        mujoco.mjv_updateScene(self.model, data, self._option, self._perturb, camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        if draw is not None:
            draw(self.scene)
        mujoco.mjr_render(self._rect, self.scene, self._mjr)
        pixels = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(pixels, None, self._rect, self._mjr)
        return pixels[::-1].copy()  # OpenGL's rows run bottom up

    def close(self) -> None:
        if self._mjr is not None:
            self._context.make_current()
            self._mjr.free()
            self._context.free()
            self._mjr = self._context = None
