"""The look of Papilio xuthus, drawn: its forewing and hindwing outline and wing pattern.

Provenance: a schematic drawn for papilio from the general shape and pattern of
P. xuthus (the Asian swallowtail) in field-guide plates, not traced from a
photograph or digitised from a specimen. The outline follows the points of
papilio's planform (papilio/data/planform_papilio_xuthus.csv), which is itself a
schematic, with the hindwing's scalloped margin, its tail and its tornal lobe
added; the forewing's hidden inner margin and the hindwing's hidden costa are
assumptions. The pattern is the species' ground plan as field guides show it:
on the upper side, black veins on a black forewing with yellow streaks in the
discal cell, a postdiscal band of yellow spots and a submarginal row of small
yellow spots; a yellow hindwing base, a black outer band holding blue lunules
and yellow submarginal lunules, a black tail, and a red eyespot with a black
pupil at the tornus. The underside is the same plan in paler colours, as on
the insect. A digitised outline (Owens et al. 2020's landmarks of Papilio
wings, Dryad doi:10.5061/dryad.p2ngf1vmn, are one public source of vein-end
positions) would replace OUTLINE's points.

``python -m papilio.physics.xuthus_look [FOLDER]`` writes look_papilio_xuthus.csv and
look_papilio_xuthus.png (papilio/data by default); tests/test_looks.py checks that the
shipped files are what this module draws.
"""

from __future__ import annotations

import io
import pathlib
import sys

import numpy as np

from papilio.physics import looks

NAME = "look_papilio_xuthus"
TEXTURE_PX = 1024
"""Side of the drawn texture, pixels (512 a quadrant: 0.11 mm a pixel on a 5.5 cm wing)."""
SUPERSAMPLE = 2
"""Drawn at this many times the texture's side, then reduced: smooth edges."""

UPPER = {"ground": (22, 20, 18), "yellow": (244, 206, 60), "blue": (52, 96, 200),
         "red": (214, 40, 30)}
"""The upper side's colours, sRGB: black, the yellow of the cells, the lunules' blue and
the eyespot's red."""
UNDER = {"ground": (92, 80, 62), "yellow": (246, 232, 170), "blue": (156, 170, 194),
         "red": (226, 118, 64)}
"""The underside's: the same plan, paler (browner black, cream yellow, orange eyespot)."""

# the outline, in the planform's frame (span, chord), m; the forewing's costa, apex and
# outer margin and the hindwing's outer margin and tail are the planform's points or
# lie between them
_FORE = [(0.0000, 0.0040), (0.0100, 0.0095), (0.0200, 0.0135), (0.0300, 0.0165),
         (0.0400, 0.0185), (0.0490, 0.0190), (0.0535, 0.0130), (0.0510, 0.0040),
         (0.0470, -0.0040), (0.0425, -0.0108), (0.0360, -0.0097), (0.0280, -0.0078),
         (0.0180, -0.0050), (0.0080, -0.0020), (0.0015, 0.0000)]
_HIND_COSTA = [(0.0008, -0.0010), (0.0060, 0.0012), (0.0150, 0.0008), (0.0250, -0.0018),
               (0.0340, -0.0055), (0.0405, -0.0088), (0.0422, -0.0112)]
_HIND_TIPS = [(0.0422, -0.0112), (0.0339, -0.0184), (0.0255, -0.0257), (0.0170, -0.0330)]
"""Vein ends along the hindwing's outer margin, apex to tail: scallops between them."""
_TAIL = [(0.0170, -0.0330), (0.0158, -0.0380), (0.0148, -0.0430), (0.0138, -0.0460),
         (0.0124, -0.0465), (0.0114, -0.0450), (0.0116, -0.0400), (0.0116, -0.0352)]
_HIND_ANAL = [(0.0116, -0.0352), (0.0098, -0.0342), (0.0080, -0.0322), (0.0070, -0.0300),
              (0.0045, -0.0240), (0.0025, -0.0150), (0.0008, -0.0060), (0.0008, -0.0010)]
SCALLOP_M = 0.0008
"""Depth of the hindwing margin's scallops between vein ends, m."""


def _catmull_rom(points, per: int = 8, closed: bool = False) -> np.ndarray:
    """A smooth curve through points (n, 2), per points a span (centripetal ends mirrored)."""
    p = np.asarray(points, dtype=float)
    ext = (np.vstack([p[-1], p, p[0], p[1]]) if closed
           else np.vstack([2 * p[0] - p[1], p, 2 * p[-1] - p[-2]]))
    out = []
    t = np.linspace(0, 1, per, endpoint=False)[:, None]
    for i in range(1, len(ext) - 2):
        p0, p1, p2, p3 = ext[i - 1], ext[i], ext[i + 1], ext[i + 2]
        out.append(0.5 * (2 * p1 + (p2 - p0) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t**2
                          + (3 * p1 - p0 - 3 * p2 + p3) * t**3))
    if not closed:
        out.append(p[-1:])
    return np.vstack(out)


def _scallops(tips, depth: float, per: int = 10) -> np.ndarray:
    """Quadratic Bezier arcs from tip to tip, each dipping depth toward the wing's root."""
    out = []
    t = np.linspace(0, 1, per, endpoint=False)[:, None]
    for a, b in zip(np.asarray(tips[:-1], float), np.asarray(tips[1:], float)):
        middle = (a + b) / 2
        control = middle - 2 * depth * middle / np.linalg.norm(middle)
        out.append((1 - t) ** 2 * a + 2 * t * (1 - t) * control + t**2 * b)
    return np.vstack(out)


def outline() -> dict[str, np.ndarray]:
    """Each part's closed polygon (n, 2), (span, chord), m."""
    fore = _catmull_rom(_FORE, closed=True)
    hind = np.vstack([_catmull_rom(_HIND_COSTA)[:-1], _scallops(_HIND_TIPS, SCALLOP_M),
                      _catmull_rom(_TAIL, per=4)[:-1], _catmull_rom(_HIND_ANAL)[:-1]])
    return {part: np.vstack([polygon, polygon[:1]]).round(5)
            for part, polygon in (("fore", fore), ("hind", hind))}


def outline_csv() -> str:
    """The outline as look.outline reads it, with its provenance."""
    lines = ["# Forewing and hindwing of Papilio xuthus as papilio draws them (the [look]",
             "# outline): each part a closed polygon, in the planform's frame (span outward",
             "# from the wing root, chord forward), m.",
             "# Provenance: a schematic drawn for papilio (papilio.physics.xuthus_look, which",
             "# writes this file) over the points of planform_papilio_xuthus.csv, itself a",
             "# schematic of field-guide plates; not digitised from a specimen.",
             "part,span_m,chord_m"]
    for part, polygon in outline().items():
        lines += [f"{part},{span:.5f},{chord:.5f}" for span, chord in polygon]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ the pattern

# veins as (start, end) in (span, chord), m; the ends are snapped onto the outline.
# Each wing's list runs from the costa to the inner margin; the last is the inner
# (anal) margin itself, which bounds the last space between veins and is not drawn.
_FORE_CELL = ((0.0020, 0.0030), (0.0255, 0.0098), (0.0215, -0.0012), (0.0020, 0.0005))
"""The forewing's discal cell: its base on the costal side, its two ends, its base."""
_FORE_VEINS = [((0.0180, 0.0078), (0.0360, 0.0180)), ((0.0235, 0.0093), (0.0430, 0.0188)),
               ((0.0255, 0.0098), (0.0480, 0.0190)), ((0.0255, 0.0098), (0.0530, 0.0135)),
               ((0.0250, 0.0070), (0.0522, 0.0075)), ((0.0240, 0.0042), (0.0500, 0.0015)),
               ((0.0226, 0.0010), (0.0478, -0.0035)), ((0.0200, -0.0010), (0.0455, -0.0078)),
               ((0.0140, -0.0006), (0.0430, -0.0104)), ((0.0015, -0.0002), (0.0380, -0.0096)),
               ((0.0015, -0.0008), (0.0300, -0.0085))]
_HIND_CELL = ((0.0030, -0.0012), (0.0215, -0.0068), (0.0175, -0.0135), (0.0030, -0.0040))
_HIND_VEINS = [((0.0030, -0.0008), (0.0405, -0.0088)), ((0.0215, -0.0068), (0.0422, -0.0112)),
               ((0.0210, -0.0085), (0.0339, -0.0184)), ((0.0200, -0.0105), (0.0255, -0.0257)),
               ((0.0185, -0.0125), (0.0131, -0.0462)), ((0.0150, -0.0125), (0.0098, -0.0342)),
               ((0.0110, -0.0085), (0.0072, -0.0302)), ((0.0030, -0.0045), (0.0040, -0.0222)),
               ((0.0008, -0.0030), (0.0020, -0.0120))]
_TAIL_BASE_S = 0.80
"""Along the tail's vein, where the tail leaves the wing (a share of the vein)."""
VEIN_M = 0.00032
"""Width of a drawn vein, m."""


class _Canvas:
    """A supersampled texture and the map from a part's (span, chord) to its pixels."""

    def __init__(self, polygons: dict[str, np.ndarray]):
        from PIL import Image, ImageDraw

        self.side = TEXTURE_PX * SUPERSAMPLE
        self.image = Image.new("RGB", (self.side, self.side))
        self.draw = ImageDraw.Draw(self.image)
        self.polygons = polygons

    def pixels(self, part: str, face: str, points) -> list[tuple[float, float]]:
        uv = looks.texcoords(self.polygons[part], np.asarray(points, float).reshape(-1, 2),
                             part, face)
        return [tuple(p) for p in uv * self.side]

    def fill(self, part, face, points, colour) -> None:
        self.draw.polygon(self.pixels(part, face, points), fill=colour)

    def line(self, part, face, points, colour, width_m: float) -> None:
        width = width_m / looks.quadrant_box(self.polygons[part])[1] * self.side / 2
        self.draw.line(self.pixels(part, face, points), fill=colour,
                       width=max(1, round(width)), joint="curve")

    def png(self) -> bytes:
        from PIL import Image, PngImagePlugin

        info = PngImagePlugin.PngInfo()
        info.add_text("Source", "papilio.physics.xuthus_look: a vector drawing of Papilio"
                      " xuthus's wing pattern from field-guide plates, not a photograph")
        buffer = io.BytesIO()
        self.image.resize((TEXTURE_PX, TEXTURE_PX), Image.LANCZOS).save(
            buffer, format="PNG", pnginfo=info, optimize=True)
        return buffer.getvalue()


def _snap(polygon: np.ndarray, veins) -> list[np.ndarray]:
    """Each vein as (start, end) with its end moved onto the nearest outline point."""
    out = []
    for start, end in veins:
        nearest = polygon[np.argmin(np.linalg.norm(polygon - np.asarray(end), axis=1))]
        out.append(np.array([start, nearest], dtype=float))
    return out


def _vein_curve(vein: np.ndarray, s) -> np.ndarray:
    """Points at shares s of a vein, bowed slightly toward the costa like a real vein."""
    s = np.asarray(s, float)[:, None]
    a, b = vein
    bow = np.array([-(b - a)[1], (b - a)[0]]) * 0.06  # a tenth of its length, sideways
    return (1 - s) * a + s * b + 4 * s * (1 - s) * bow


def _space(front: np.ndarray, back: np.ndarray, s0, s1, t0, t1, rounded: float = 0.5,
           n: int = 24) -> np.ndarray:
    """A rounded patch of the space between two veins: shares s0..s1 along them and
    t0..t1 across, its corners rounded (0 square, 1 an ellipse)."""
    angle = np.linspace(0, 2 * np.pi, 4 * n, endpoint=False)
    power = 2 / max(rounded, 1e-3)  # a superellipse: 2 an ellipse, large a rectangle
    c, s_ = np.cos(angle), np.sin(angle)
    x = np.sign(c) * np.abs(c) ** (2 / power)
    y = np.sign(s_) * np.abs(s_) ** (2 / power)
    s = (s0 + s1) / 2 + (s1 - s0) / 2 * x
    t = ((t0 + t1) / 2 + (t1 - t0) / 2 * y)[:, None]
    return (1 - t) * _vein_curve(front, s) + t * _vein_curve(back, s)


def _lunule(front, back, s_mid, thick, depth) -> np.ndarray:
    """A crescent across the space between two veins at share s_mid, its horns toward
    the margin: thick across, curving depth toward the margin at the veins."""
    t = np.linspace(0.16, 0.84, 20)
    bend = depth * (2 * t - 1) ** 2
    outer = s_mid + thick / 2 + bend
    inner = s_mid - thick / 2 + 1.6 * bend
    s = np.concatenate([outer, inner[::-1]])
    tt = np.concatenate([t, t[::-1]])[:, None]
    return np.array([(1 - w) * _vein_curve(front, [u])[0] + w * _vein_curve(back, [u])[0]
                     for u, w in zip(s, tt[:, 0])])


def _circle(centre, radius, n=48) -> np.ndarray:
    angle = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.asarray(centre) + radius * np.column_stack([np.cos(angle), np.sin(angle)])


def _draw_fore(canvas: _Canvas, face: str, colours: dict, grow: float) -> None:
    polygon = canvas.polygons["fore"]
    canvas.fill("fore", face, polygon, colours["ground"])
    veins = _snap(polygon, _FORE_VEINS)
    yellow = colours["yellow"]
    # the discal cell's streaks, from its base toward its end
    upper, lower = (np.array([_FORE_CELL[0], _FORE_CELL[1]]),
                    np.array([_FORE_CELL[3], _FORE_CELL[2]]))
    for t in (0.2, 0.42, 0.64, 0.84):
        canvas.fill("fore", face, _space(upper, lower, 0.10, 0.78, t - 0.055 * grow,
                                          t + 0.055 * grow, 0.9), yellow)
    canvas.fill("fore", face, _space(upper, lower, 0.86, 0.97, 0.15, 0.85, 0.7), yellow)
    # the postdiscal band (spots growing toward the inner margin) and the submarginal row
    band = [(0.50, 0.62), (0.46, 0.62), (0.46, 0.64), (0.40, 0.62), (0.38, 0.64),
            (0.36, 0.66), (0.34, 0.70), (0.32, 0.74), (0.34, 0.76), (0.30, 0.78)]
    for k, (front, back) in enumerate(zip(veins[:-1], veins[1:])):
        s0, s1 = band[k]
        middle, half = (s0 + s1) / 2, (s1 - s0) / 2 * grow
        canvas.fill("fore", face, _space(front, back, middle - half, middle + half, 0.14,
                                          0.86, 0.7), yellow)
        canvas.fill("fore", face, _space(front, back, 0.88, 0.95, 0.28, 0.72, 0.9), yellow)
    # the yellow streak along the inner margin, behind the last vein
    canvas.fill("fore", face, _space(veins[-2], veins[-1], 0.05, 0.30, 0.2, 0.8, 0.9), yellow)
    for vein in [upper, lower] + veins[:-1]:
        canvas.line("fore", face, _vein_curve(vein, np.linspace(0, 1, 20)),
                    colours["ground"], VEIN_M)
    canvas.line("fore", face, [_FORE_CELL[1], _FORE_CELL[2]], colours["ground"], VEIN_M)


def _draw_hind(canvas: _Canvas, face: str, colours: dict, grow: float) -> None:
    polygon = canvas.polygons["hind"]
    canvas.fill("hind", face, polygon, colours["ground"])
    veins = _snap(polygon, _HIND_VEINS)
    yellow = colours["yellow"]
    upper, lower = (np.array([_HIND_CELL[0], _HIND_CELL[1]]),
                    np.array([_HIND_CELL[3], _HIND_CELL[2]]))
    canvas.fill("hind", face, _space(upper, lower, 0.03, 0.97, 0.06, 0.94, 0.6), yellow)
    band = 0.52 + 0.08 * (grow - 1)  # where the black band begins, a share of each vein
    for k, (front, back) in enumerate(zip(veins[:-1], veins[1:])):
        tail = _TAIL_BASE_S if k in (3, 4) else 1.0  # the spaces beside the tail's vein
        canvas.fill("hind", face, _space(front, back, 0.0, band * tail, 0.07, 0.93, 0.5),
                    yellow)
        if k == 0 or k >= len(veins) - 3:
            continue  # under the forewing, and the spaces at the tornus (the eyespot's)
        canvas.fill("hind", face, _lunule(front, back, 0.68 * tail, 0.06, 0.05),
                    colours["blue"])
        canvas.fill("hind", face, _lunule(front, back, 0.87 * tail, 0.06, 0.06), yellow)
    # the tornal eyespot: red, with a black pupil and blue above it
    centre = np.array([0.0084, -0.0290])
    canvas.fill("hind", face, _circle(centre + (0.0012, 0.0012), 0.0021), colours["blue"])
    canvas.fill("hind", face, _circle(centre, 0.0019), colours["red"])
    canvas.fill("hind", face, _circle(centre + (0.0002, -0.0003), 0.0008), colours["ground"])
    for vein in [upper, lower] + veins[:-1]:
        canvas.line("hind", face, _vein_curve(vein, np.linspace(0, 1, 20)),
                    colours["ground"], VEIN_M)
    canvas.line("hind", face, [_HIND_CELL[1], _HIND_CELL[2]], colours["ground"], VEIN_M)


def texture_png() -> bytes:
    """The look's texture as a PNG (looks' quadrant layout), TEXTURE_PX a side."""
    canvas = _Canvas(outline())
    for face, colours, grow in (("upper", UPPER, 1.0), ("under", UNDER, 1.25)):
        _draw_fore(canvas, face, colours, grow)
        _draw_hind(canvas, face, colours, grow)
    return canvas.png()


def write(folder: pathlib.Path) -> list[pathlib.Path]:
    """Write the outline CSV and the texture PNG into folder; returns their paths."""
    csv_path, png_path = folder / f"{NAME}.csv", folder / f"{NAME}.png"
    csv_path.write_text(outline_csv())
    png_path.write_bytes(texture_png())
    return [csv_path, png_path]


if __name__ == "__main__":
    from papilio.data import DATA_DIR

    for path in write(pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else DATA_DIR):
        print(path)
