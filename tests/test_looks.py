"""The butterfly's look: the shipped drawing, its fit to the plate, no effect on the
physics, the drawn abdomen on its hinge, bad [look] files refused, and MuJoCo's render
showing the pattern's colours in the proportions the texture has."""

import dataclasses
import io

import mujoco
import numpy as np
import pytest
from matplotlib.path import Path
from PIL import Image

from papilio import cli
from papilio.data import DATA_DIR
from papilio.physics import aero, looks, model, morphology, xuthus_look

COLOURS = ("black", "yellow", "blue", "red")


def classify(rgb: np.ndarray) -> dict[str, np.ndarray]:
    """Masks of the pattern's colours in an (..., 3) uint8 image: black (veins, bands,
    body), yellow (cells, lunules), blue (lunules) and red (the eyespot); the sky, the
    pale ground and the underside's paler colours are none of them."""
    r, g, b = (rgb[..., k].astype(int) for k in range(3))
    return {"black": np.maximum(np.maximum(r, g), b) < 75,
            "yellow": (r > 150) & (g > 110) & (b < 0.55 * g) & (g <= r),
            "blue": (b > r + 60) & (b > g + 30) & (r < 100),
            "red": (r > 140) & (g < 0.45 * r) & (b < 0.45 * r)}


def fractions(rgb: np.ndarray, where: np.ndarray | None = None) -> dict[str, float]:
    """Each colour's share of the pixels (where given) that are one of them."""
    masks = classify(rgb)
    if where is not None:
        masks = {name: mask & where for name, mask in masks.items()}
    total = sum(int(mask.sum()) for mask in masks.values())
    return {name: int(mask.sum()) / total for name, mask in masks.items()}


def expected_fractions(butterfly=None) -> dict[str, float]:
    """The colours of the upper side seen from above, from the texture itself: the
    forewing where it is, the hindwing elsewhere, sampled on a grid over the outline."""
    look = looks.LookParams()
    polygons = looks.outline(look)
    texture = np.asarray(Image.open(io.BytesIO(looks.texture_png(look))).convert("RGB"))
    low = np.min([p.min(axis=0) for p in polygons.values()], axis=0)
    high = np.max([p.max(axis=0) for p in polygons.values()], axis=0)
    grid = np.stack(np.meshgrid(*(np.linspace(a, b, 400) for a, b in zip(low, high))),
                    axis=-1).reshape(-1, 2)
    fore = Path(polygons["fore"]).contains_points(grid)
    hind = Path(polygons["hind"]).contains_points(grid) & ~fore
    side = texture.shape[0]
    samples = []
    for part, inside in (("fore", fore), ("hind", hind)):
        uv = looks.texcoords(polygons[part], grid[inside], part, "upper")
        samples.append(texture[(uv[:, 1] * side).astype(int), (uv[:, 0] * side).astype(int)])
    return fractions(np.concatenate(samples))


def test_the_shipped_look_is_what_its_generator_draws():
    assert (DATA_DIR / "look_papilio_xuthus.csv").read_text() == xuthus_look.outline_csv()
    shipped = np.asarray(Image.open(DATA_DIR / "look_papilio_xuthus.png"), dtype=float)
    drawn = np.asarray(Image.open(io.BytesIO(xuthus_look.texture_png())), dtype=float)
    assert shipped.shape == drawn.shape == (1024, 1024, 3)
    assert np.abs(shipped - drawn).mean() < 0.5  # the same drawing (to a resampler's rounding)
    assert (DATA_DIR / "look_papilio_xuthus.png").stat().st_size < 300_000


def test_the_drawn_wing_keeps_to_the_plate():
    """Fore- and hindwing together cover the aerodynamic plate, and add to it only the
    scallops' and the tail's few per cent."""
    butterfly = morphology.preset("ooe2009")
    plate = morphology.wing_outline(butterfly)[:, ::-1]  # (span, chord), m
    planform = morphology.read_table(butterfly.planform, ("span_m", "chord_m"))
    scale = butterfly.wing_length_m / np.hypot(*planform.T).max()
    drawn = [Path(polygon * scale) for polygon in looks.outline(looks.LookParams()).values()]
    grid = np.stack(np.meshgrid(np.linspace(-0.002, 0.058, 600),
                                np.linspace(-0.05, 0.025, 750)), axis=-1).reshape(-1, 2)
    in_plate = Path(np.vstack([[0, 0], plate, [0, 0]])).contains_points(grid)
    in_drawn = drawn[0].contains_points(grid) | drawn[1].contains_points(grid)
    covered = (in_plate & in_drawn).sum() / in_plate.sum()
    added = (in_drawn & ~in_plate).sum() / in_plate.sum()
    assert covered > 0.97 and added < 0.08, (covered, added)
    overlap = (drawn[0].contains_points(grid) & drawn[1].contains_points(grid)).sum()
    assert overlap / in_plate.sum() > 0.05  # two shapes, the forewing over the hindwing


def _physics(m: mujoco.MjModel) -> dict:
    """What the physics reads of each rigid body (by name), and the panels per body."""
    data = mujoco.MjData(m)
    panels = aero.panel_forces(m, data)
    bodies = [m.body(b).name for b in range(m.nbody) if m.body_mass[b] > 0]
    return {"bodies": bodies,
            "mass": [m.body(name).mass.tobytes() for name in bodies],
            "inertia": [m.body(name).inertia.tobytes() for name in bodies],
            "ipos": [m.body(name).ipos.tobytes() for name in bodies],
            "iquat": [m.body(name).iquat.tobytes() for name in bodies],
            "panels": {m.body(b).name: int(n) for b, n in enumerate(
                np.bincount(panels.body, minlength=m.nbody)) if n},
            "nv": m.nv, "nu": m.nu}


def _other_look(tmp_path) -> looks.LookParams:
    """An artist's look: a smaller outline and a plain 256-pixel texture."""
    image = tmp_path / "plain.png"
    Image.new("RGB", (256, 256), (200, 40, 160)).save(image)
    outline = tmp_path / "outline.csv"
    rows = ["part,span_m,chord_m"]
    for part, polygon in looks.outline(looks.LookParams()).items():
        rows += [f"{part},{s:.6f},{c:.6f}" for s, c in polygon * 0.9]
    outline.write_text("\n".join(rows) + "\n")
    return looks.LookParams(texture=str(image), outline=str(outline))


@pytest.mark.parametrize("abdomen_mass_kg", [0.0, 1e-4])
def test_the_look_changes_no_mass_inertia_or_panel(tmp_path, abdomen_mass_kg):
    butterfly = dataclasses.replace(morphology.preset("ooe2009"),
                                    abdomen_mass_kg=abdomen_mass_kg)
    shipped = model.build(butterfly)
    other = model.build(butterfly, look=_other_look(tmp_path))
    bare = shipped.spec.copy()  # the same butterfly with no look at all
    for b in range(shipped.model.nbody):
        name = shipped.model.body(b).name
        if name.endswith((model.LOOK, model.WING_LOOK)):
            bare.delete(bare.body(name))
    physics = _physics(shipped.model)
    assert physics == _physics(other.model) == _physics(bare.compile())
    wing, body = morphology.panel_counts(butterfly)
    assert sum(physics["panels"].values()) == 2 * wing + body
    if not abdomen_mass_kg:  # the paper's model: 0.319 g, 228 panels
        assert physics["panels"] == {"body": body, "wing_left": wing, "wing_right": wing}
        assert 2 * wing + body == 228
        assert shipped.model.body_mass.sum() == pytest.approx(0.319e-3)
    looked = [shipped.model.body(b).name for b in range(shipped.model.nbody)
              if shipped.model.body(b).name.endswith((model.LOOK, model.WING_LOOK))]
    assert all(shipped.model.body(name).mass[0] == 0 for name in looked) and len(looked) >= 3


def test_the_drawn_abdomen_moves_on_its_hinge():
    butterfly = dataclasses.replace(morphology.preset("ooe2009"), abdomen_mass_kg=1e-4)
    m = model.build(butterfly, with_plugin=False).model
    look = m.body(f"{model.ABDOMEN}{model.LOOK}")
    assert look.parentid[0] == m.body(model.ABDOMEN).id
    tip = [g for g in range(m.ngeom) if m.geom_bodyid[g] == look.id][-2]  # the last segment
    data = mujoco.MjData(m)
    heights = []
    for angle in (0.0, 0.4):
        data.qpos[m.joint(model.ABDOMEN).qposadr[0]] = angle
        mujoco.mj_kinematics(m, data)
        heights.append(data.geom_xpos[tip][2] - data.xpos[m.body(model.BODY).id][2])
    assert heights[1] - heights[0] > 0.004  # a tail 15 mm behind the hinge rises 0.4 rad


@pytest.fixture()
def bad_files(tmp_path):
    text = tmp_path / "text.png"
    text.write_text("not an image\n")
    wide = tmp_path / "wide.png"
    Image.new("RGB", (512, 256)).save(wide)
    odd = tmp_path / "odd.png"
    Image.new("RGB", (300, 300)).save(odd)
    grey = tmp_path / "grey.png"
    Image.new("L", (256, 256)).save(grey)
    shipped = (DATA_DIR / "look_papilio_xuthus.csv").read_text().splitlines()
    rows = [line for line in shipped if not line.startswith("#")]
    open_outline = tmp_path / "open.csv"
    open_outline.write_text("\n".join(row for row in rows if not row.startswith("hind"))
                            + "\n" + "\n".join([r for r in rows if r.startswith("hind")][:-1]))
    crossing = tmp_path / "crossing.csv"
    crossing.write_text("part,span_m,chord_m\nfore,0,0\nfore,0.02,0.02\nfore,0.02,0\n"
                        "fore,0,0.02\nfore,0,0\nhind,0,0\nhind,0.02,0\nhind,0,-0.02\nhind,0,0\n")
    no_hind = tmp_path / "fore_only.csv"
    no_hind.write_text("\n".join(row for row in rows if not row.startswith("hind")) + "\n")
    return tmp_path


@pytest.mark.parametrize("key, name, message", [
    ("texture", "missing.png", "cannot read look.texture"),
    ("texture", "text.png", "is not a PNG file"),
    ("texture", "wide.png", "is 512 x 256 pixels"),
    ("texture", "odd.png", "is 300 x 300 pixels"),
    ("texture", "grey.png", "mode L"),
    ("outline", "open.csv", "the hind outline must be closed"),
    ("outline", "crossing.csv", "the fore outline crosses itself"),
    ("outline", "fore_only.csv", "the hind outline must be closed"),
])
def test_a_bad_look_is_refused_by_its_key_and_nothing_is_written(bad_files, capsys, key, name,
                                                                 message):
    out = bad_files / "run"
    assert cli.main(["fly", "--out", str(out), "--duration", "0.01", "--quiet", "--set",
                     f"look.{key}={bad_files / name}"]) == 2
    error = capsys.readouterr().err
    assert f"look.{key}" in error and message in error, error
    assert not out.exists()


def test_mujocos_render_shows_the_pattern_in_its_proportions():
    """From above, wings spread: the wings' pixels are black, yellow, blue and red in
    the shares of the texture's upper side (the body adds a little black)."""
    butterfly = model.build(with_plugin=False)
    m = butterfly.model
    data = mujoco.MjData(m)
    mujoco.mj_kinematics(m, data)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = data.xpos[butterfly.body_id]
    camera.distance, camera.azimuth, camera.elevation = 0.2, 180.0, -90.0
    with mujoco.Renderer(m, 480, 640) as renderer:
        renderer.update_scene(data, camera)
        frame = renderer.render()
    seen, expected = fractions(frame), expected_fractions()
    for colour in ("black", "yellow"):
        assert seen[colour] == pytest.approx(expected[colour], abs=0.06), (seen, expected)
    for colour in ("blue", "red"):
        assert 0.5 * expected[colour] < seen[colour] < 2 * expected[colour], (seen, expected)
    assert expected["blue"] > 0.01 and expected["red"] > 0.002  # small, but there
    print("render from above", seen, "texture", expected)
    # seen from below, the paler underside: no upper-side blue or red, and no yellow
    # but the abdomen's belly
    camera.elevation = 90.0
    with mujoco.Renderer(m, 480, 640) as renderer:
        renderer.update_scene(data, camera)
        below, above = classify(renderer.render()), classify(frame)
    for colour in ("yellow", "blue", "red"):
        assert below[colour].sum() < 0.05 * above[colour].sum(), colour
