"""The docs' figure of the butterfly's look: a close-up of MuJoCo's render beside the
schematic that the texture draws (papilio.physics.xuthus_look), its pattern elements named.

    .venv/bin/python studies/look_figure.py [--out docs/figures/look_xuthus.png]
"""

from __future__ import annotations

import argparse
import io
import pathlib

import papilio  # noqa: F401  (selects an offscreen OpenGL before mujoco is imported)
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mujoco
import numpy as np
from PIL import Image

from papilio.physics import looks, model

# where the schematic's labels point, (span, chord) m on the texture's upper side, and
# where their text stands from there, texture pixels (right, down)
LABELS = {
    "fore": [("cell streaks", (0.010, 0.0030), (-20, -150)),
             ("postdiscal band", (0.038, 0.0050), (-120, -190)),
             ("submarginal spots", (0.0500, 0.0050), (-200, 160))],
    "hind": [("yellow cells", (0.016, -0.010), (120, -60)),
             ("blue lunules", (0.027, -0.0200), (60, 120)),
             ("yellow lunules", (0.034, -0.0170), (-40, 210)),
             ("red eyespot", (0.0084, -0.029), (-80, 110)),
             ("tail", (0.0128, -0.0445), (60, -20))],
}


def render(width: int = 900, height: int = 640) -> np.ndarray:
    """The butterfly from above and behind, wings spread, in MuJoCo's renderer."""
    butterfly = model.build(with_plugin=False)
    m = butterfly.model
    data = mujoco.MjData(m)
    mujoco.mj_kinematics(m, data)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = data.xpos[butterfly.body_id] + [-0.008, 0, 0]
    camera.distance, camera.azimuth, camera.elevation = 0.12, 0.0, -62.0
    with mujoco.Renderer(m, height, width) as renderer:
        renderer.update_scene(data, camera)
        return renderer.render()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path,
                        default=pathlib.Path("docs/figures/look_xuthus.png"))
    args = parser.parse_args()
    look = looks.LookParams()
    texture = np.asarray(Image.open(io.BytesIO(looks.texture_png(look))).convert("RGB"))
    polygons = looks.outline(look)
    half = texture.shape[0] // 2
    figure, axes = plt.subplots(1, 3, figsize=(12, 3.6), width_ratios=[1.4, 1, 1])
    axes[0].imshow(render())
    axes[0].set_title("MuJoCo's render, wings spread", fontsize=10)
    for ax, part in zip(axes[1:], looks.PARTS):
        column = looks.PARTS.index(part)
        ax.imshow(texture[:half, column * half:(column + 1) * half])
        for text, point, (dx, dy) in LABELS[part]:
            uv = looks.texcoords(polygons[part], np.array([point]), part, "upper")[0]
            x, y = (uv[0] * 2 - column) * half, uv[1] * 2 * half
            ax.annotate(text, (x, y), xytext=(x + dx, y + dy),
                        fontsize=8, arrowprops={"arrowstyle": "-", "lw": 0.8, "color": "white"},
                        bbox={"boxstyle": "round", "fc": "white", "lw": 0.3})
        ax.set_title(f"the texture's {part}wing, upper side", fontsize=10)
    for ax in axes:
        ax.set_axis_off()
    figure.tight_layout(pad=1.2)
    figure.savefig(args.out, dpi=80, bbox_inches="tight")
    print(args.out)


if __name__ == "__main__":
    main()
