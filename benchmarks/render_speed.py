"""Speed of the visual outputs: offscreen frames and .glb export of a 10 s flight.

Flies a 10 s flapping-only flight (altitude band off, so it lasts 10 s) into a
temporary run folder, then times: MuJoCo's offscreen renderer alone at 640x480
(scene update + render of the butterfly), the whole `papilio render` path
(kinematics, trail, H.264 encoding), and `papilio export` at 60 samples/s. Run:

    .venv/bin/python benchmarks/render_speed.py
"""

import pathlib
import tempfile
import time

from papilio import cli
from papilio.outputs import gltf, video
from papilio.runs import replay  # first: papilio sets MUJOCO_GL=egl when headless

import mujoco  # noqa: E402


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        folder = pathlib.Path(folder)
        (folder / "c.toml").write_text("[flight]\naltitude_limit_m = 1000.0\n")
        run = folder / "run"
        assert cli.main(["fly", "--config", str(folder / "c.toml"), "--out", str(run),
                         "--quiet"]) == 0
        flight = replay.load(run)
        m = flight.butterfly.model
        m.vis.quality.shadowsize = 0
        data = mujoco.MjData(m)
        with mujoco.Renderer(m, 480, 640) as renderer:
            frames = 200
            start = time.perf_counter()
            for frame in range(frames):
                data.qpos[:] = flight.sample(frame / 30)
                mujoco.mj_kinematics(m, data)
                renderer.update_scene(data, camera="track")
                renderer.render()
            alone = frames / (time.perf_counter() - start)
        result = video.render_mp4([run], folder / "v.mp4")
        start = time.perf_counter()
        gltf.export_glb([run], folder / "f.glb", fps=60)
        export_s = time.perf_counter() - start
        size = (folder / "f.glb").stat().st_size
    print(f"offscreen renderer alone, 640x480: {alone:.0f} frames/s")
    print(f"papilio render, 640x480, {result['frames']} frames of a"
          f" {result['duration_s']:.1f} s flight: {result['frames'] / result['render_s']:.0f}"
          " frames/s (with kinematics, trail, H.264)")
    print(f"papilio export of the {flight.duration_s:.1f} s flight at 60 fps: {export_s:.2f} s,"
          f" {size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
