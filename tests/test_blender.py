"""Blender as a real client of the .glb: its own glTF importer (bpy from PyPI,
headless) opens an exported flight, checked against the flight's MuJoCo poses."""

import collections
import importlib.util
import json
import os
import pathlib
import subprocess

import mujoco
import numpy as np
import pytest
from pygltflib import GLTF2

from papilio import cli
from papilio.physics import model
from papilio.runs import replay

pytestmark = pytest.mark.blender

BPY_PYTHON = pathlib.Path(os.environ.get(
    "PAPILIO_BPY_PYTHON", pathlib.Path(__file__).parents[1] / ".venv-blender/bin/python"))
"""A Python with bpy: bpy pins numpy < 2, so `make test` gives it an environment of its
own (.venv-blender) instead of papilio's."""
FPS = 50
"""The export's sample rate, 1/s: not its default (60) nor Blender's (24)."""

# Runs in a Python of its own (bpy is Blender, which owns its process): opens the
# .glb as `blender --python blender.py -- flight.glb` does, then writes what Blender
# made of it, frame by frame, as JSON.
INSPECT = """
import json, runpy, sys
import bpy

script, glb, foreign_glb, out = sys.argv[1:]
bpy.ops.wm.read_factory_settings(use_empty=True)
sys.argv = ["blender", "--python", script, "--", glb]
blender = runpy.run_path(script, run_name="__main__")
scene = bpy.context.scene
objects = {o.name: o for o in scene.objects}
frames = []
for frame in range(scene.frame_start, scene.frame_end + 1):
    scene.frame_set(frame)
    body = objects["body"].matrix_world
    frames.append({"body": [list(row) for row in body]} | {
        wing: [list(row) for row in body.inverted() @ objects[wing].matrix_world]
        for wing in ("wing_left", "wing_right")})
try:
    blender["timing"](foreign_glb)
    refusal = None
except ValueError as error:
    refusal = str(error)
def pattern(material):
    # what the importer made of a material: its image (its size, and the shares of
    # tests/test_looks.py's colour classes among its pixels), metalness, roughness
    import numpy as np
    nodes = material.node_tree.nodes
    bsdf = next(n for n in nodes if n.type == "BSDF_PRINCIPLED")
    images = [n.image for n in nodes if n.type == "TEX_IMAGE" and n.image]
    found = {"metallic": bsdf.inputs["Metallic"].default_value,
             "roughness": bsdf.inputs["Roughness"].default_value,
             "backface_culling": material.use_backface_culling,
             "base_colour_linked": bsdf.inputs["Base Color"].is_linked, "image": None}
    if images:
        image = images[0]
        pixels = np.empty(len(image.pixels), dtype=np.float32)
        image.pixels.foreach_get(pixels)
        r, g, b = (pixels.reshape(-1, 4)[:, :3] * 255).round().T
        classes = {"black": np.maximum(np.maximum(r, g), b) < 75,
                   "yellow": (r > 150) & (g > 110) & (b < 0.55 * g) & (g <= r),
                   "blue": (b > r + 60) & (b > g + 30) & (r < 100),
                   "red": (r > 140) & (g < 0.45 * r) & (b < 0.45 * r)}
        found["image"] = list(image.size)
        found["shares"] = {k: float(v.mean()) for k, v in classes.items()}
    return found


report = {
    "materials": {m.name: pattern(m) for m in bpy.data.materials if m.node_tree},
    "fps": scene.render.fps, "fps_base": scene.render.fps_base,
    "frame_start": scene.frame_start, "frame_end": scene.frame_end,
    "custom": {key: scene[key] for key in scene.keys()},
    "objects": {name: {"type": o.type, "materials": [m.name for m in o.data.materials],
                       "faces": [p.material_index for p in o.data.polygons]}
                for name, o in objects.items()},
    "actions": {a.name: list(a.frame_range) for a in bpy.data.actions},
    "frames": frames, "refusal": refusal}
with open(out, "w") as file:
    json.dump(report, file)
"""


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    """A 0.3 s flight exported at FPS, and what Blender's importer made of it."""
    folder = tmp_path_factory.mktemp("blender")
    run, glb, foreign, out = (folder / name for name in (
        "run", "flight.glb", "foreign.glb", "blender.json"))
    assert cli.main(["fly", "--out", str(run), "--duration", "0.3", "--quiet"]) == 0
    assert cli.main(["export", str(run), "--out", str(glb), "--fps", str(FPS)]) == 0
    document = GLTF2().load(str(glb))
    document.scenes[0].extras = {}  # as a .glb from before papilio wrote them, or another tool
    document.save_binary(str(foreign))
    script = importlib.util.find_spec("papilio.outputs.blender").origin
    assert BPY_PYTHON.exists(), (f"{BPY_PYTHON} is missing: `make test` creates it (or set"
                                 " PAPILIO_BPY_PYTHON to a Python with bpy)")
    result = subprocess.run([str(BPY_PYTHON), "-c", INSPECT, script, str(glb), str(foreign),
                             str(out)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    return replay.load(run), GLTF2().load(str(glb)), json.loads(out.read_text())


def test_blender_imports_body_and_wings_with_their_colour_patterns(imported):
    _, document, blender = imported
    assert {name: o["type"] for name, o in blender["objects"].items()} == {
        "body": "MESH", "wing_left": "MESH", "wing_right": "MESH"}
    for mesh in document.meshes:
        # one glTF primitive per geom, the wings' yellow fields (welded pattern bodies)
        # included: Blender keeps every triangle, with its primitive's material
        triangles = collections.Counter()
        for primitive in mesh.primitives:
            triangles[document.materials[primitive.material].name] += (
                document.accessors[primitive.attributes.POSITION].count // 3)
        seen = blender["objects"][mesh.name]
        assert collections.Counter(seen["materials"][i] for i in seen["faces"]) == triangles
    assert blender["objects"]["wing_left"]["materials"] == ["wing_pattern"]
    assert len(blender["objects"]["body"]["materials"]) == 3  # black, the eyes, yellow sides
    assert list(blender["actions"]) == ["flight"]


def test_blender_imports_the_textured_wing_pattern(imported):
    import io
    from PIL import Image
    from test_looks import classify
    from papilio.physics import looks
    _, _, blender = imported
    wing = blender["materials"]["wing_pattern"]
    png = np.asarray(Image.open(io.BytesIO(looks.texture_png(looks.LookParams()))))
    assert wing["image"] == [png.shape[1], png.shape[0]] and wing["base_colour_linked"]
    for colour, mask in classify(png).items():  # the same picture, every colour
        assert wing["shares"][colour] == pytest.approx(mask.mean(), abs=0.002), colour
        assert wing["shares"][colour] > 0.0005  # the red eyespot: 0.08 % of the picture
    for material in blender["materials"].values():  # non-metallic, slightly rough, both sides
        assert material["metallic"] == 0.0 and not material["backface_culling"]
        assert material["roughness"] == pytest.approx(looks.ROUGHNESS)


def test_blender_scene_runs_at_the_sample_rate_over_the_flight(imported):
    flight, _, blender = imported
    frames = round(flight.duration_s * FPS)
    assert frames == 15
    assert (blender["fps"], blender["fps_base"]) == (FPS, 1.0)
    assert (blender["frame_start"], blender["frame_end"]) == (0, frames)
    assert blender["actions"]["flight"] == pytest.approx([0, frames], abs=1e-4)
    assert blender["custom"] == pytest.approx({"papilio_fps": FPS,
                                               "papilio_duration_s": flight.duration_s})
    assert "no papilio_fps and papilio_duration_s" in blender["refusal"]


def test_wings_flap_relative_to_the_body_as_in_mujoco(imported):
    flight, _, blender = imported
    m = flight.butterfly.model
    pos, quat = flight.poses(np.arange(len(blender["frames"])) / FPS)
    body = m.body(model.BODY).id

    def rotation(q):
        matrix = np.zeros(9)
        mujoco.mju_quat2Mat(matrix, q)
        return matrix.reshape(3, 3)

    for wing_name in model.WINGS:
        wing = m.body(wing_name).id
        angles = []
        for frame, seen in enumerate(blender["frames"]):
            seen_body, seen_wing = np.array(seen["body"]), np.array(seen[wing_name])
            # Blender is Z-up like MuJoCo: its world and each body's frame are MuJoCo's
            np.testing.assert_allclose(seen_body[:3, 3], pos[frame, body], atol=1e-5)
            turn = rotation(quat[frame, body]).T @ rotation(quat[frame, wing])
            np.testing.assert_allclose(seen_wing[:3, :3], turn, atol=1e-4)
            np.testing.assert_allclose(
                seen_wing[:3, 3], rotation(quat[frame, body]).T
                @ (pos[frame, wing] - pos[frame, body]), atol=1e-5)
            angles.append(np.degrees(np.arccos(np.clip((np.trace(seen_wing[:3, :3]) - 1) / 2,
                                                       -1, 1))))
        assert np.ptp(angles) > 30.0  # the wing turns on its hinge over the flight
