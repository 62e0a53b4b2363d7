"""A flight as an MP4 video, rendered offscreen by MuJoCo.

Two cameras (papilio.outputs.framing.CAMERAS): "follow" stands close (the wingspan
40 % of the frame width) and looks at the butterflies' centre of mass averaged
over one wingbeat, centred in time, so that the beat does not shake it and it
does not lag; "wide" holds every whole track in one fixed view when the
wingspan still spans at least 5 % of the width there (at most 12 %), and
otherwise follows at 5 %. Either camera stands far enough back that every
butterfly is inside the frame in every frame. The body's centre-of-mass track
is drawn as a trail, the points of a flight's course as translucent spheres of
the pass radius (orange until the flight passes one, then green), and several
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

from papilio.outputs import framing
from papilio.runs import replay, folders as runs


class VideoError(ValueError):
    """A video option is invalid or rendering is unavailable; the message says which."""


CAMERAS = tuple(framing.CAMERAS)
"""The cameras of render_mp4 (see the module's docstring)."""


def _check(name: str, value: float, low: float, high: float) -> None:
    if not (np.isfinite(value) and low <= value <= high):
        raise VideoError(f"{name} must be in [{low:g}, {high:g}], got {value}")


def render_mp4(run_dirs: list[pathlib.Path], out: pathlib.Path, width: int = 640,
               height: int = 480, fps: float = 30.0, slowmo: float = 1.0,
               spacing_m: float = 0.3, trail: bool = True, camera: str = "follow",
               progress: Callable[[int, int], None] | None = None) -> dict:
    """Render the flights of run_dirs into one MP4; the file appears whole or not at all.

    Args:
      width, height: frame size, pixels.
      fps: frames per second of the video.
      slowmo: how many times slower than real time (1: real time).
      spacing_m: sideways shift between the flights, m.
      trail: draw each body's centre-of-mass track.
      camera: one of CAMERAS.

    Returns:
      {"frames", "duration_s" (of the flight), "video_s", "render_s" (wall),
      "wingspan_share" (the wingspan's share of the frame width at the look-at point)}.
    """
    _check_options(width, height, fps, slowmo, camera)
    runs.check_file_destination(pathlib.Path(out), example="flight.mp4")
    flights = [replay.load(run_dir) for run_dir in run_dirs]
    m = flights[0].butterfly.model
    duration = max(flight.duration_s for flight in flights)
    nframe = max(1, int(round(duration * slowmo * fps)) + 1)
    times = np.arange(nframe) / (fps * slowmo)  # flight time shown by each frame, s
    times[-1] = duration  # the last frame shows the last sample
    tracks = [flight.com_track(flight.time_s) + flight.offset(i, spacing_m)
              for i, flight in enumerate(flights)]
    wingspan = framing.wingspan_m(flights[0].butterfly.butterfly)
    shot = framing.CAMERAS[camera]
    lookat, distance = _aim(shot, flights, tracks, times, wingspan, m.vis.global_.fovy,
                            width / height)
    renderer = _open_renderer(m, width, height)
    try:
        scene = _Scene(flights, tracks if trail else None, spacing_m, renderer)
        scene.camera.azimuth, scene.camera.elevation = (shot.view.azimuth_deg,
                                                        shot.view.elevation_deg)
        scene.camera.distance = distance
        start = time.perf_counter()
        with runs.atomic_path(pathlib.Path(out), suffix=".mp4") as temporary, \
                imageio.get_writer(str(temporary), fps=fps, codec="libx264", quality=8,
                                   macro_block_size=2, ffmpeg_log_level="error") as writer:
            for frame, time_s in enumerate(times):
                writer.append_data(scene.render(time_s, lookat[frame]))
                if progress:
                    progress(frame + 1, nframe)
    finally:
        renderer.close()
    share = framing.distance_for_wingspan(wingspan, 1.0, m.vis.global_.fovy,
                                          width / height) / distance
    return {"frames": nframe, "duration_s": duration, "video_s": nframe / fps,
            "render_s": time.perf_counter() - start, "wingspan_share": share}


def _check_options(width: int, height: int, fps: float, slowmo: float, camera: str) -> None:
    """Raise VideoError naming the first option out of its range."""
    _check("--width", width, 16, 3840)
    _check("--height", height, 16, 2160)
    if width % 2 or height % 2:
        raise VideoError(f"--width and --height must be even (H.264), got {width}x{height}")
    _check("--fps", fps, 1, 240)
    _check("--slowmo", slowmo, 0.01, 1000)
    if camera not in CAMERAS:
        raise VideoError(f"--camera must be one of {', '.join(CAMERAS)}, got {camera!r}")


def _open_renderer(m: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """An offscreen renderer of width x height for m, without shadows."""
    m.vis.quality.shadowsize = 0  # shadows cost half the frame rate on a CPU renderer
    m.vis.global_.offwidth, m.vis.global_.offheight = max(width, 640), max(height, 480)
    try:
        return mujoco.Renderer(m, height, width, max_geom=20000)
    except Exception as error:  # the GL back ends raise several types
        raise VideoError(
            f"offscreen rendering is unavailable ({error}): install EGL (Debian: libegl1"
            " libegl-mesa0 libgl1-mesa-dri) and set MUJOCO_GL=egl before mujoco is"
            " imported") from None


class _Scene:
    """The flights side by side at any time of their flight, with their courses and
    (given tracks) their trails, seen by a free camera."""

    def __init__(self, flights: list[replay.Flight], tracks: list[np.ndarray] | None,
                 spacing_m: float, renderer: mujoco.Renderer):
        self.flights, self.tracks, self.spacing_m = flights, tracks, spacing_m
        self.renderer = renderer
        self.datas = [mujoco.MjData(flight.butterfly.model) for flight in flights]
        self.option = mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE

    def render(self, time_s: float, lookat: np.ndarray) -> np.ndarray:
        """(height, width, 3) uint8: the frame at flight time time_s, looking at lookat."""
        for i, (flight, data) in enumerate(zip(self.flights, self.datas)):
            data.qpos[:] = flight.sample(time_s)
            data.qpos[0:3] += flight.offset(i, self.spacing_m)
            mujoco.mj_kinematics(flight.butterfly.model, data)
        self.camera.lookat[:] = lookat
        scene = self.renderer.scene
        self.renderer.update_scene(self.datas[0], camera=self.camera,
                                   scene_option=self.option)
        for flight, data in zip(self.flights[1:], self.datas[1:]):
            mujoco.mjv_addGeoms(flight.butterfly.model, data, self.option, mujoco.MjvPerturb(),
                                mujoco.mjtCatBit.mjCAT_DYNAMIC, scene)
        for i, flight in enumerate(self.flights):  # each flight's course
            if flight.targets_m is not None:
                _draw_targets(scene, flight, flight.offset(i, self.spacing_m), time_s)
        for flight, track in zip(self.flights, self.tracks or ()):
            _draw_trail(scene, track, time_s, flight)
        return self.renderer.render()


def _aim(shot: framing.Camera, flights: list[replay.Flight], tracks: list[np.ndarray],
         times_s: np.ndarray, wingspan: float, fovy_deg: float,
         aspect: float) -> tuple[np.ndarray, float]:
    """The camera's look-at point at each frame (F, 3), m, and its distance, m.

    tracks: each flight's centre-of-mass track at its samples, (S_i, 3) m.
    """
    centres = np.stack([track[framing.nearest(flight, times_s)]
                        for flight, track in zip(flights, tracks)], axis=1)  # (F, N, 3)
    follow = framing.follow_path(flights, tracks, times_s, wingspan)
    reach = framing.REACH * wingspan
    far, near = (framing.distance_for_wingspan(wingspan, share, fovy_deg, aspect)
                 for share in shot.wingspan_share)  # at the least and the largest share
    if shot.whole_track:
        points = np.concatenate(tracks)
        middle = (points.min(axis=0) + points.max(axis=0)) / 2
        whole = framing.distance_to_fit(points - middle, reach, shot.view, fovy_deg, aspect)
        if whole <= far:
            return np.broadcast_to(middle, follow.shape), max(whole, near)
    every = framing.distance_to_fit(centres - follow[:, None], reach, shot.view, fovy_deg,
                                    aspect)  # every butterfly in every frame
    return follow, max(far, every)


_TARGET_RGBA = np.array([0.95, 0.55, 0.1, 0.35], dtype=np.float32)
_PASSED_RGBA = np.array([0.2, 0.75, 0.3, 0.35], dtype=np.float32)


def _draw_targets(scene: mujoco.MjvScene, flight: replay.Flight, shift: np.ndarray,
                  time_s: float) -> None:
    """A translucent sphere of the pass radius at each point of the flight's
    course: orange until the flight passes it, then green (a moving target: where
    it is, orange)."""
    for k, point in enumerate(flight.shown_targets(time_s)):
        if scene.ngeom >= scene.maxgeom:
            return
        passed = flight.reached_s is not None and flight.shown_reached_s[k] <= time_s
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE,
                            np.full(3, flight.target_radius_m), point + shift,
                            np.eye(3).ravel(), _PASSED_RGBA if passed else _TARGET_RGBA)
        scene.ngeom += 1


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
