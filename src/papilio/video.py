"""A flight as an MP4 video, rendered offscreen by MuJoCo.

The camera follows the butterflies (smoothly, so that the wingbeat does not
shake it), the body's centre-of-mass track is drawn as a trail, and several
flights can share the scene, each shifted to the side. Rendering needs an
offscreen OpenGL: EGL (the default on a headless Linux, see papilio/__init__).
"""

from __future__ import annotations

import pathlib
import time
from typing import Callable

import imageio.v2 as imageio
import mujoco
import numpy as np

from papilio import model, replay, runs


class VideoError(ValueError):
    """A video option is invalid or rendering is unavailable; the message says which."""


def _check(name: str, value: float, low: float, high: float) -> None:
    if not (np.isfinite(value) and low <= value <= high):
        raise VideoError(f"{name} must be in [{low:g}, {high:g}], got {value}")


def render_mp4(run_dirs: list[pathlib.Path], out: pathlib.Path, width: int = 640,
               height: int = 480, fps: float = 30.0, slowmo: float = 1.0,
               spacing_m: float = 0.3, trail: bool = True,
               progress: Callable[[int, int], None] | None = None) -> dict:
    """Render the flights of run_dirs into one MP4; the file appears whole or not at all.

    Args:
      width, height: frame size, pixels.
      fps: frames per second of the video.
      slowmo: how many times slower than real time (1: real time).
      spacing_m: sideways shift between the flights, m.
      trail: draw each body's centre-of-mass track.

    Returns:
      {"frames", "duration_s" (of the flight), "video_s", "render_s" (wall)}.
    """
    _check("--width", width, 16, 3840)
    _check("--height", height, 16, 2160)
    if width % 2 or height % 2:
        raise VideoError(f"--width and --height must be even (H.264), got {width}x{height}")
    _check("--fps", fps, 1, 240)
    _check("--slowmo", slowmo, 0.01, 1000)
    flights = [replay.load(run_dir) for run_dir in run_dirs]
    m = flights[0].butterfly.model
    m.vis.quality.shadowsize = 0  # shadows cost half the frame rate on a CPU renderer
    m.vis.global_.offwidth, m.vis.global_.offheight = max(width, 640), max(height, 480)
    try:
        renderer = mujoco.Renderer(m, height, width, max_geom=20000)
    except Exception as error:  # the GL back ends raise several types
        raise VideoError(
            f"offscreen rendering is unavailable ({error}): install EGL (Debian: libegl1"
            " libegl-mesa0 libgl1-mesa-dri) and set MUJOCO_GL=egl before mujoco is"
            " imported") from None
    try:
        datas = [mujoco.MjData(flight.butterfly.model) for flight in flights]
        option = mujoco.MjvOption()
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.azimuth, camera.elevation = 120.0, -20.0
        camera.distance = 0.35 + spacing_m * (len(flights) - 1)
        follow = 1.0 - np.exp(-1.0 / (fps * slowmo * _CAMERA_LAG_S))  # per frame, any frame rate
        duration = max(flight.duration_s for flight in flights)
        nframe = max(1, int(round(duration * slowmo * fps)) + 1)
        body = m.body(model.BODY).id
        tracks = [flight.com_track(flight.time_s) + flight.offset(i, spacing_m)
                  for i, flight in enumerate(flights)]
        start = time.perf_counter()
        with runs.atomic_path(pathlib.Path(out), suffix=".mp4") as temporary, \
                imageio.get_writer(str(temporary), fps=fps, codec="libx264", quality=8,
                                   macro_block_size=2, ffmpeg_log_level="error") as writer:
            lookat = None
            for frame in range(nframe):
                time_s = frame / (fps * slowmo)  # flight time shown by this frame
                centres = []
                for i, (flight, data) in enumerate(zip(flights, datas)):
                    data.qpos[:] = flight.sample(time_s)
                    data.qpos[0:3] += flight.offset(i, spacing_m)
                    mujoco.mj_kinematics(flight.butterfly.model, data)
                    centres.append(data.xipos[body].copy())
                target = np.mean(centres, axis=0)
                lookat = target if lookat is None else lookat + follow * (target - lookat)
                camera.lookat[:] = lookat
                renderer.update_scene(datas[0], camera=camera, scene_option=option)
                for flight, data in zip(flights[1:], datas[1:]):
                    mujoco.mjv_addGeoms(flight.butterfly.model, data, option,
                                        mujoco.MjvPerturb(), mujoco.mjtCatBit.mjCAT_DYNAMIC,
                                        renderer.scene)
                if trail:
                    for flight, track in zip(flights, tracks):
                        _draw_trail(renderer.scene, track, time_s, flight)
                writer.append_data(renderer.render())
                if progress:
                    progress(frame + 1, nframe)
    finally:
        renderer.close()
    return {"frames": nframe, "duration_s": duration, "video_s": nframe / fps,
            "render_s": time.perf_counter() - start}


_CAMERA_LAG_S = 0.2
"""Time constant of the camera following the butterflies, s of flight."""
_TRAIL_SEGMENTS = 400
_TRAIL_RGBA = np.array([0.85, 0.25, 0.15, 0.9], dtype=np.float32)


def _draw_trail(scene: mujoco.MjvScene, track: np.ndarray, time_s: float,
                flight: replay.Flight) -> None:
    """Line segments along the track up to time_s, at most _TRAIL_SEGMENTS of them."""
    dt = flight.time_s[1] - flight.time_s[0]
    last = int(min(len(track) - 1, round(time_s / dt)))
    if last < 1:
        return
    points = track[np.unique(np.linspace(0, last, _TRAIL_SEGMENTS + 1).astype(int))]
    for a, b in zip(points[:-1], points[1:]):
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3),
                            np.zeros(9), _TRAIL_RGBA)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, 2.0, a, b)
        scene.ngeom += 1
