"""Videos and glTF from run folders: real renders, a real validator, bad input."""

import json
import pathlib
import subprocess

import imageio.v2 as imageio
import pytest
from pygltflib import GLTF2

from papilio import cli

TOOLS = pathlib.Path(__file__).resolve().parents[1] / "web"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("visual") / "run"
    assert cli.main(["fly", "--out", str(out), "--duration", "0.4", "--quiet"]) == 0
    return out


def validate(path):
    result = subprocess.run(["node", str(TOOLS / "validate_gltf.mjs"), str(path)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_glb_passes_the_khronos_validator(run_dir, tmp_path):
    out = tmp_path / "flight.glb"
    assert cli.main(["export", str(run_dir), "--out", str(out)]) == 0
    report = validate(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    document = GLTF2().load(str(out))
    assert [n.name for n in document.nodes] == ["body", "wing_left", "wing_right"]
    channels = document.animations[0].channels
    assert sorted((c.target.node, c.target.path) for c in channels) == [
        (0, "rotation"), (0, "translation"), (1, "rotation"), (1, "translation"),
        (2, "rotation"), (2, "translation")]
    times = document.accessors[document.animations[0].samplers[0].input]
    assert times.count == 25 and times.max[0] == pytest.approx(0.4)  # 60 samples/s
    # Y-up, metres: the body starts 1 m above the ground
    assert document.nodes[0].translation == pytest.approx([0.0, 1.0, 0.0], abs=1e-9)


def test_glb_of_two_flights_has_two_butterflies(run_dir, tmp_path):
    out = tmp_path / "two.glb"
    assert cli.main(["export", str(run_dir), str(run_dir), "--out", str(out)]) == 0
    report = validate(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    document = GLTF2().load(str(out))
    assert len(document.nodes) == 6
    assert document.nodes[3].translation[2] == pytest.approx(0.3)  # shifted to the side


def test_video_follows_the_flight(run_dir, tmp_path):
    out = tmp_path / "flight.mp4"
    assert cli.main(["render", str(run_dir), "--out", str(out), "--quiet", "--width", "320",
                     "--height", "240"]) == 0
    frames = [frame for frame in imageio.get_reader(str(out))]
    assert len(frames) == 13  # 0.4 s at 30 frames/s, both ends
    assert frames[0].shape == (240, 320, 3)
    for frame in (frames[0], frames[-1]):
        assert frame.std() > 10  # sky, ground and butterfly, not a blank image
    # the butterfly (yellow wings) stays in the middle of the picture
    middle = frames[-1][60:180, 80:240].astype(float)
    yellow = (middle[..., 0] > 150) & (middle[..., 1] > 120) & (middle[..., 2] < 110)
    assert yellow.sum() > 20


def test_slow_motion_stretches_the_video_of_two_flights(run_dir, tmp_path):
    out = tmp_path / "slow.mp4"
    assert cli.main(["render", str(run_dir), str(run_dir), "--out", str(out), "--quiet",
                     "--slowmo", "4", "--width", "160", "--height", "120", "--no-trail"]) == 0
    assert sum(1 for _ in imageio.get_reader(str(out))) == 49


@pytest.mark.parametrize("damage, message", [
    (lambda d: (d / "trajectory.npz").unlink(), "trajectory.npz is missing"),
    (lambda d: (d / "trajectory.npz").write_bytes(
        (d / "trajectory.npz").read_bytes()[:500]), "truncated or corrupt"),
    (lambda d: (d / "config.toml").write_text("[flight\n"), "not valid TOML"),
])
def test_broken_run_folder_is_refused_without_output(run_dir, tmp_path, capsys, damage,
                                                     message):
    import shutil
    broken = tmp_path / "broken"
    shutil.copytree(run_dir, broken)
    damage(broken)
    for command, name in (("render", "v.mp4"), ("export", "g.glb")):
        assert cli.main([command, str(broken), "--out", str(tmp_path / name)]) == 2
        assert message in capsys.readouterr().err
        assert not (tmp_path / name).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken"]  # no temporary left


def test_bad_render_options_are_refused(run_dir, tmp_path, capsys):
    assert cli.main(["render", str(run_dir), "--out", str(tmp_path / "v.mp4"),
                     "--width", "5"]) == 2
    assert "--width must be in" in capsys.readouterr().err
    assert not (tmp_path / "v.mp4").exists()


def test_viewer_plays_the_flight_in_headless_chromium(run_dir, tmp_path):
    from papilio import viewer
    server, _ = viewer.serve_in_thread([run_dir, run_dir], port=0)
    try:
        shot = tmp_path / "viewer.png"
        result = subprocess.run(["node", str(TOOLS / "check_viewer.mjs"),
                                 viewer.address(server), str(shot)],
                                capture_output=True, text=True, timeout=180)
        assert result.returncode == 0, result.stderr
        report = json.loads(result.stdout.strip().splitlines()[-1])
    finally:
        server.shutdown()
        server.server_close()
    assert report["errors"] == [] and report["viewerErrors"] == []
    assert report["foreign"] == []  # everything from the local server: works offline
    assert report["duration"] == pytest.approx(0.4, abs=0.02)
    assert report["second"] != report["first"]  # the animation advances
    assert report["stillPaused"] == report["paused"]  # and the pause button stops it
    assert report["plots"] == 6  # three plots of each of the two runs beside the scene
    image = imageio.imread(shot).astype(float)
    assert image.shape[0] == 700 and image[..., :3].std() > 20  # not a blank page


def test_viewer_refuses_a_port_in_use(run_dir, capsys):
    import socket
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert cli.main(["view", str(run_dir), "--port", str(port)]) == 2
    assert f"port {port}" in capsys.readouterr().err


def test_render_that_fails_midway_leaves_nothing(run_dir, tmp_path, monkeypatch):
    from papilio import video

    class Broken:
        calls = 0

        def __init__(self, writer):
            self.writer = writer

        def __enter__(self):
            self.writer.__enter__()
            return self

        def __exit__(self, *exc):
            return self.writer.__exit__(*exc)

        def append_data(self, frame):
            Broken.calls += 1
            if Broken.calls == 5:
                raise OSError("disk full")
            self.writer.append_data(frame)

    real = video.imageio.get_writer
    monkeypatch.setattr(video.imageio, "get_writer", lambda *a, **k: Broken(real(*a, **k)))
    out = tmp_path / "v.mp4"
    assert cli.main(["render", str(run_dir), "--out", str(out), "--quiet", "--width", "160",
                     "--height", "120"]) == 2
    assert Broken.calls == 5  # it did fail in the middle of the video
    assert list(tmp_path.iterdir()) == []  # neither the video nor its temporary file


def test_odd_sizes_and_bad_ports_are_refused(run_dir, tmp_path, capsys):
    assert cli.main(["render", str(run_dir), "--out", str(tmp_path / "v.mp4"),
                     "--width", "321"]) == 2
    assert "even" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["view", str(run_dir), "--port", "70000"])
    assert "0 to 65535" in capsys.readouterr().err


def test_run_folders_are_readable_by_others(run_dir):
    assert run_dir.stat().st_mode & 0o055 == 0o055
