"""Videos and glTF from run folders: real renders, a real validator, bad input."""

import json
import pathlib
import subprocess

import imageio.v2 as imageio
import numpy as np
import pytest
from pygltflib import GLTF2

from papilio import cli
from papilio.outputs import framing

TOOLS = pathlib.Path(__file__).resolve().parents[1] / "web"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("visual") / "run"
    assert cli.main(["fly", "--out", str(out), "--duration", "0.4", "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def long_run(tmp_path_factory):
    """A 1 s flight: it falls back 1.4 m, far enough to leave a lagging camera behind."""
    out = tmp_path_factory.mktemp("visual") / "long"
    assert cli.main(["fly", "--out", str(out), "--duration", "1.0", "--quiet"]) == 0
    return out


def butterfly_box(image, neighbours_needed=1):
    """The pixel bounding box (top, bottom, left, right) of the butterflies in an
    RGB image: black (body, antennae, the pattern's black) or yellow (the pattern's
    yellow) pixels, which the light sky, the grey-green ground and the red trail never
    are, each with at least neighbours_needed such neighbours; None if none."""
    rgb = image[..., :3].astype(int)
    red, green, blue = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    yellow = (red > 60) & (green > 0.7 * red) & (green < 1.05 * red) & (blue < 0.5 * red)
    found = (rgb.max(axis=-1) < 70) | yellow
    padded = np.pad(found, 1)  # keep pixels with found neighbours: no lone codec noise
    neighbours = sum(padded[1 + dy:padded.shape[0] - 1 + dy, 1 + dx:padded.shape[1] - 1 + dx]
                     for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx)
    found &= neighbours >= neighbours_needed
    if not found.any():
        return None
    rows, cols = np.flatnonzero(found.any(axis=1)), np.flatnonzero(found.any(axis=0))
    return rows[0], rows[-1], cols[0], cols[-1]


def framed_widths(frames):
    """Check that the butterflies are inside every frame, off its edges; return each
    frame's butterfly width over the frame's width."""
    widths = []
    for index, frame in enumerate(frames):
        box = butterfly_box(frame)
        assert box is not None, f"frame {index}: no butterfly in view"
        top, bottom, left, right = box
        height, width = frame.shape[:2]
        assert top > 0 and left > 0 and bottom < height - 1 and right < width - 1, (
            f"frame {index}: the butterfly touches the edge, box {box} in {width}x{height}")
        widths.append((right - left + 1) / width)
    return np.array(widths)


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
    # the wings' pattern: the look's PNG embedded once, on a textured, non-metallic,
    # slightly rough, double-sided material that every wing primitive uses with its UVs
    from papilio.physics import looks
    assert len(document.images) == 1 and document.images[0].mimeType == "image/png"
    image = document.images[0]
    view = document.bufferViews[image.bufferView]
    blob = document.binary_blob()
    assert blob[view.byteOffset:view.byteOffset + view.byteLength] == looks.texture_png(
        looks.LookParams())
    textured = [i for i, material in enumerate(document.materials)
                if material.pbrMetallicRoughness.baseColorTexture is not None]
    assert [document.materials[i].name for i in textured] == ["wing_pattern"]
    for material in document.materials:
        pbr = material.pbrMetallicRoughness
        assert material.doubleSided and pbr.metallicFactor == 0.0
        assert pbr.roughnessFactor == looks.ROUGHNESS
    for mesh in document.meshes[1:]:  # the wings: four sheets each, all textured
        assert len(mesh.primitives) == 4
        for primitive in mesh.primitives:
            assert primitive.material == textured[0]
            uv = document.accessors[primitive.attributes.TEXCOORD_0]
            assert uv.type == "VEC2" and uv.count == document.accessors[
                primitive.attributes.POSITION].count
    body = document.meshes[0].primitives  # head, eyes, antennae, thorax, abdomen segments
    assert len(body) > 20 and all(p.attributes.TEXCOORD_0 is None for p in body)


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
    # its pattern's blue lunules show in the video (the red eyespot is a few pixels at
    # 320 x 240: tests/test_looks.py measures both on a still)
    from test_looks import classify
    assert max(int(classify(frame)["blue"].sum()) for frame in frames) > 5


@pytest.mark.parametrize("camera, least, largest", [
    ("follow", 0.04, 0.40),  # README: wingspan 40 % of the width; the box 7 to 28 %
    ("wide", 0.005, 0.12),  # README: wingspan 5 to 12 % of the width; the box 1 to 4 %
])
def test_camera_keeps_the_butterfly_in_frame_at_its_size(long_run, tmp_path, camera, least,
                                                         largest):
    out = tmp_path / "flight.mp4"
    assert cli.main(["render", str(long_run), "--out", str(out), "--quiet", "--camera",
                     camera]) == 0
    widths = framed_widths(imageio.get_reader(str(out)))
    assert len(widths) == 31  # every frame of 1 s at 30 frames/s looked at
    assert least <= widths.min() and widths.max() <= largest, widths
    # the wings are open square enough in some phase of each beat: not a dot
    assert widths.max() >= 0.5 * framing.CAMERAS[camera].wingspan_share[0]


@pytest.mark.parametrize("camera", ["follow", "wide"])
def test_camera_keeps_two_flights_in_frame(long_run, tmp_path, camera):
    out = tmp_path / "two.mp4"
    assert cli.main(["render", str(long_run), str(long_run), "--out", str(out), "--quiet",
                     "--camera", camera, "--fps", "15"]) == 0
    framed_widths(imageio.get_reader(str(out)))


def test_camera_does_not_depend_on_the_frame_rate(long_run, tmp_path):
    boxes = {}
    for fps in (15, 30):
        out = tmp_path / f"{fps}.mp4"
        assert cli.main(["render", str(long_run), "--out", str(out), "--quiet", "--fps",
                         str(fps), "--width", "320", "--height", "240"]) == 0
        # without lines a pixel wide (the antennae), which the codec may keep in one video
        # and smear in the other
        boxes[fps] = [butterfly_box(frame, neighbours_needed=3)
                      for frame in imageio.get_reader(str(out))]
    # the same flight time, every 1/15 s, shows the butterfly at the same place
    assert np.abs(np.array(boxes[15]) - np.array(boxes[30][::2])).max() <= 2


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
    assert cli.main(["render", str(run_dir), "--out", str(tmp_path / "v.mp4"),
                     "--camera", "top"]) == 2
    assert "--camera must be one of follow, wide, got 'top'" in capsys.readouterr().err
    assert not (tmp_path / "v.mp4").exists()


def _viewer_report(run_dirs, shot, share=0.5):
    """check_viewer.mjs's report of the viewer of run_dirs in headless Chromium, each
    flight followed in turn at share of the flight."""
    from papilio.outputs import viewer
    server, _ = viewer.serve_in_thread(run_dirs, port=0)
    try:
        result = subprocess.run(["node", str(TOOLS / "check_viewer.mjs"),
                                 viewer.address(server), str(shot), str(share)],
                                capture_output=True, text=True, timeout=180)
        assert result.returncode == 0, result.stderr
        return json.loads(result.stdout.strip().splitlines()[-1])
    finally:
        server.shutdown()
        server.server_close()


def _wings_level_share(run_dir):
    """The share of run_dir's flight where its wings are closest to level on a
    downstroke, past its first wingbeat: its upper side faces the follow camera."""
    from papilio.runs import replay
    flight = replay.load(run_dir)
    flap = flight.qpos[:, flight.butterfly.flap_qpos[0]]
    later = flight.time_s > 0.1
    falling = np.gradient(flap) < 0
    index = np.flatnonzero(later & falling)[np.argmin(np.abs(flap[later & falling]))]
    return float(flight.time_s[index] / flight.duration_s)


def test_viewer_plays_the_flight_in_headless_chromium(run_dir, tmp_path):
    shot = tmp_path / "viewer.png"
    report = _viewer_report([run_dir, run_dir], shot, _wings_level_share(run_dir))
    assert report["errors"] == [] and report["viewerErrors"] == []
    assert report["foreign"] == []  # everything from the local server: works offline
    assert report["duration"] == pytest.approx(0.4, abs=0.02)
    assert report["second"] != report["first"]  # the animation advances
    assert report["stillPaused"] == report["paused"]  # and the pause button stops it
    assert report["plots"] == 6  # three plots of each of the two runs beside the scene
    image = imageio.imread(shot).astype(float)
    assert image.shape[0] == 700 and image[..., :3].std() > 20  # not a blank page
    # the first butterfly inside the scene, framed by the follow camera's rule
    canvas = report["canvas"]
    left, top = round(canvas["x"]), round(canvas["y"])
    scene = imageio.imread(shot)[top:top + round(canvas["height"]),
                                 left:left + round(canvas["width"])]
    widths = framed_widths([scene])
    assert 0.04 <= widths[0] <= 0.40
    # followed in turn at the same time, the two butterflies (the same flight) show the
    # same colours: the first one's right wing is not all black, and the ground is drawn
    first, second = report["flights"]
    assert first["yellow"] > 1000 and second["yellow"] > 1000
    for colour in ("yellow", "black", "blue"):
        assert first[colour] == pytest.approx(second[colour], rel=0.05), colour
    assert first["ground"] > 1000 and second["ground"] > 1000
    # wings level, the upper side to the camera: the pattern's colours in about the
    # texture's shares (seen at a slant, with the body's black; the red trail crosses
    # the view, so red is only bounded below)
    from test_looks import expected_fractions
    expected = expected_fractions()
    seen = {colour: first[colour] for colour in ("black", "yellow", "blue", "red")}
    total = sum(seen.values())
    shares = {colour: count / total for colour, count in seen.items()}
    assert shares["black"] == pytest.approx(expected["black"], abs=0.12), (shares, expected)
    assert shares["yellow"] == pytest.approx(expected["yellow"], abs=0.12), (shares, expected)
    assert 0.4 * expected["blue"] < shares["blue"] < 2.5 * expected["blue"], (shares, expected)
    assert shares["red"] > 0.4 * expected["red"], (shares, expected)


def test_viewer_refuses_a_port_in_use(run_dir, capsys):
    import socket
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert cli.main(["view", str(run_dir), "--port", str(port)]) == 2
    assert f"port {port}" in capsys.readouterr().err


def test_render_that_fails_midway_leaves_nothing(run_dir, tmp_path, monkeypatch):
    from papilio.outputs import video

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


def test_framing_rule_has_the_documented_numbers():
    follow, wide = framing.CAMERAS["follow"], framing.CAMERAS["wide"]  # README's numbers
    assert follow.wingspan_share == (0.40, 0.40) and not follow.whole_track
    assert wide.wingspan_share == (0.05, 0.12) and wide.whole_track
    assert (follow.view.azimuth_deg, follow.view.elevation_deg) == (50.0, -35.0)
    assert (wide.view.azimuth_deg, wide.view.elevation_deg) == (90.0, -20.0)
    assert framing.EDGE_MARGIN == 0.05
    from papilio.physics import morphology
    assert framing.wingspan_m(morphology.preset("ooe2009")) == pytest.approx(0.1125, abs=1e-4)
    # a wingspan at the distance of a share spans that share of the frame's width
    distance = framing.distance_for_wingspan(0.1, 0.25, 45.0, 4 / 3)
    assert 0.1 / (2 * distance * np.tan(np.radians(22.5)) * 4 / 3) == pytest.approx(0.25)


def test_spheres_fitted_by_the_framing_rule_touch_the_margin():
    view, fovy, aspect, radius = framing.CAMERAS["follow"].view, 45.0, 16 / 9, 0.05
    offsets = np.array([[0.0, 0.0, 0.0], [0.3, -0.1, 0.2]])
    distance = framing.distance_to_fit(offsets, radius, view, fovy, aspect)
    forward, right, up = view.axes()
    direction = np.random.default_rng(0).normal(size=(20000, 3))
    surface = radius * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    points = (offsets[:, None] + surface).reshape(-1, 3)  # relative to the look-at point
    depth = distance + points @ forward
    half = np.tan(np.radians(fovy) / 2) * (1 - 2 * framing.EDGE_MARGIN)
    extent = max(np.abs(points @ right / depth).max() / (half * aspect),
                 np.abs(points @ up / depth).max() / half)
    assert extent == pytest.approx(1.0, abs=2e-3)  # inside, and no further back than needed


def test_reach_holds_the_butterfly_in_any_pose():
    import mujoco
    from papilio.physics import model
    butterfly = model.build(with_plugin=False)
    m, data = butterfly.model, mujoco.MjData(butterfly.model)
    reach = framing.REACH * framing.wingspan_m(butterfly.butterfly)
    farthest = 0.0
    for flap in np.linspace(*butterfly.butterfly.flap_range_rad, 7):
        for feather in np.linspace(*butterfly.butterfly.feather_range_rad, 3):
            data.qpos[butterfly.flap_qpos], data.qpos[butterfly.feather_qpos] = flap, feather
            mujoco.mj_kinematics(m, data)
            for geom in np.flatnonzero(m.geom_type == mujoco.mjtGeom.mjGEOM_MESH):
                mesh = m.geom_dataid[geom]
                vertices = m.mesh_vert[m.mesh_vertadr[mesh]:m.mesh_vertadr[mesh]
                                       + m.mesh_vertnum[mesh]]
                world = data.geom_xpos[geom] + vertices @ data.geom_xmat[geom].reshape(3, 3).T
                farthest = max(farthest, np.linalg.norm(
                    world - data.xipos[butterfly.body_id], axis=1).max())
    assert 0.9 * reach < farthest <= reach


@pytest.fixture(scope="module")
def course_run(tmp_path_factory):
    """The swallowtail flapping 0.4 s along a course of two points: it passes the
    first, 0.3 m ahead, and not the second, 0.3 m to the side."""
    folder = tmp_path_factory.mktemp("course")
    targets = folder / "course.csv"
    targets.write_text("x,y,z\n0.3,0,0\n0.3,0.3,0\n")
    out = folder / "run"
    assert cli.main(["fly", "--preset", "swallowtail", "--task", "waypoints", "--targets",
                     str(targets), "--out", str(out), "--duration", "0.4", "--quiet"]) == 0
    return out


def _coloured(frame, hue):
    """Pixels of the target spheres: orange (not passed) or green (passed), which the
    sky, ground, trail and butterfly are not."""
    rgb = frame[..., :3].astype(int)
    red, green, blue = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    if hue == "orange":
        return int(((red > green + 25) & (green > blue + 25) & (red > 150)).sum())
    return int(((green > red + 25) & (green > blue + 25)).sum())


def test_a_course_is_drawn_in_the_video_and_turns_green_when_passed(course_run, tmp_path):
    from papilio.runs import replay
    flight = replay.load(course_run)
    summary = json.loads((course_run / "summary.json").read_text())
    assert summary["course"]["passed"] == 1
    np.testing.assert_allclose(flight.targets_m - flight.com_track(np.zeros(1))[0],
                               [[0.3, 0, 0], [0.3, 0.3, 0]], atol=1e-12)
    out = tmp_path / "course.mp4"
    assert cli.main(["render", str(course_run), "--out", str(out), "--quiet", "--width", "320",
                     "--height", "240", "--camera", "wide", "--no-trail"]) == 0
    frames = [frame for frame in imageio.get_reader(str(out))]
    passed = summary["course"]["reached_s"][0]
    assert 0 < passed < 0.4
    first, last = frames[0], frames[-1]
    assert _coloured(first, "orange") > 200 and _coloured(first, "green") < 50
    assert _coloured(last, "green") > 200  # the first point, passed
    assert _coloured(last, "orange") > 200  # the second, not


def test_a_flight_that_ends_on_its_last_point_ends_its_video_there(tmp_path):
    targets = tmp_path / "course.csv"
    targets.write_text("x,y,z\n0.3,0,0\n")
    run = tmp_path / "run"
    assert cli.main(["fly", "--preset", "swallowtail", "--task", "waypoints", "--targets",
                     str(targets), "--out", str(run), "--duration", "0.4", "--quiet"]) == 0
    summary = json.loads((run / "summary.json").read_text())
    assert summary["terminated"] == "course_complete"
    from papilio.runs import replay
    flight = replay.load(run)  # passed after the last sample: shown passed at it
    assert flight.reached_s[0] > flight.duration_s == flight.shown_reached_s[0]
    out = tmp_path / "course.mp4"
    assert cli.main(["render", str(run), "--out", str(out), "--quiet", "--width", "320",
                     "--height", "240", "--camera", "wide", "--no-trail", "--fps", "7"]) == 0
    last = [frame for frame in imageio.get_reader(str(out))][-1]
    assert _coloured(last, "green") > 200 and _coloured(last, "orange") < 50


def test_the_viewer_draws_each_courses_points(course_run, run_dir, tmp_path):
    from papilio.outputs import viewer
    files = viewer.site([course_run, run_dir])
    runs = json.loads(files["/api/runs"])
    assert len(runs[0]["targets"]) == 2 and "targets" not in runs[1]
    assert runs[0]["reached_s"][1] is None and runs[0]["target_radius_m"] == 0.1
    report = _viewer_report([course_run, run_dir], tmp_path / "shot.png")
    assert report["errors"] == [] and report["viewerErrors"] == []
    assert report["targets"] == 2
