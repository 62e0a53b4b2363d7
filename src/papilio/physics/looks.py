"""What the butterfly looks like: its wings' drawn shapes and pattern, apart from the physics.

Each wing's aerodynamic plate (papilio.physics.morphology.wing_mesh) is one flat outline,
as in Ooe et al. Its look is drawn on the same rigid body: a forewing over a hindwing,
each a sheet on either face of the plate with that face's texture, the upper side and
the paler underside. papilio.physics.model puts the look on bodies welded to the wings
that carry neither mass nor aerodynamic panels, and hides the plates (GEOM_GROUP_PHYSICS).

A look is two files, the keys of [look]:

- texture: an RGB or RGBA PNG, square, its side a power of two from 256 to 4096 pixels, in
  four quadrants: the forewing's upper side (top left), the hindwing's (top right), the
  forewing's underside (bottom left), the hindwing's (bottom right). Each quadrant shows
  its shape as the right wing seen from above, root on the left and leading edge up: the
  shape's bounding box, made square about its centre and grown by QUADRANT_MARGIN of its
  side on each edge, fills the quadrant. An underside quadrant shows each point of the
  underside where the upper side's quadrant shows the same point (seen through the wing).
- outline: a CSV with the header ``part,span_m,chord_m`` and two closed polygons (each
  ends on its first point), ``fore`` and ``hind``, in the planform table's frame and units
  (span outward from the wing root, chord forward, papilio/data/planform_*.csv); papilio
  scales it as it scales the planform, so it keeps to the plate where it should.
"""

from __future__ import annotations

import csv
import dataclasses
import io
from typing import ClassVar

import numpy as np

from papilio import files, parameters
from papilio.parameters import param
from papilio.physics import morphology

PARTS = ("fore", "hind")
"""The drawn shapes of a wing, from top to bottom: the forewing lies over the hindwing."""
SIDES = ("upper", "under")
QUADRANT_MARGIN = 0.03
"""Border of each texture quadrant around its shape's box, as a share of the box's side."""
MIN_TEXTURE_PX, MAX_TEXTURE_PX = 256, 4096
"""Smallest and largest side of a look's texture, pixels."""
MAX_TEXTURE_BYTES = 64 << 20
"""Largest texture file papilio reads, bytes."""
MAX_OUTLINE_POINTS = 2000
"""Most points of a drawn outline, both parts together."""
SHEET_GAP_M = 5e-5
"""Spacing of the four sheets across the plate (fore upper, fore under, hind upper, hind
under, from top to bottom), m: far enough apart for a renderer's depth test, too close to
see."""
METALLIC = 0.0
"""Metalness of every drawn surface (a butterfly's scales are not metal)."""
ROUGHNESS = 0.7
"""Roughness of every drawn surface: slightly rough, a soft highlight (assumption)."""


class LookError(ValueError):
    """A look's file is missing or malformed; the message names the key."""


@dataclasses.dataclass(frozen=True)
class LookParams:
    """The drawn wings: a texture of their patterns and the outline it is drawn in."""

    SECTION: ClassVar[str] = "look"
    """Its config section."""

    texture: str = param(
        "look_papilio_xuthus.png", unit="",
        source="papilio.physics.xuthus_look: vector drawing of P. xuthus's pattern from"
               " field-guide plates, not a photograph (the file's tEXt chunk says so too)",
        doc="Wing pattern PNG, square, 256 to 4096 px a side (a power of two), in four"
            " quadrants: fore upper, hind upper / fore under, hind under (papilio.physics.looks)."
            " A file in papilio/data or a path.")
    outline: str = param(
        "look_papilio_xuthus.csv", unit="", source="see the file",
        doc="Forewing and hindwing outline CSV (part,span_m,chord_m; each part a closed"
            " polygon in the planform's frame and units). A file in papilio/data or a path.")

    def validate(self) -> None:
        """Raise LookError naming the key of the first file that is missing or malformed."""
        parameters.check(self, self.SECTION, LookError)
        texture_png(self)
        outline(self)


def texture_png(look: LookParams) -> bytes:
    """The texture's PNG bytes, checked: a PNG, square, its side a power of two in
    [MIN_TEXTURE_PX, MAX_TEXTURE_PX]; raises LookError naming look.texture."""
    from PIL import Image  # only where a look is read: the physics never needs it

    path = morphology.resolve_data_file(look.texture)
    what = "look.texture"
    data = files.read_bytes(path, MAX_TEXTURE_BYTES, what, LookError)
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        raise LookError(f"{what}: {files.shown(path)} is not a PNG file")
    try:
        with Image.open(io.BytesIO(data)) as image:
            size, mode = image.size, image.mode
            image.load()
    except (OSError, ValueError, SyntaxError) as error:
        raise LookError(f"{what}: {files.shown(path)} is not a readable PNG ({error})") from None
    side = size[0]
    if (size[0] != size[1] or not MIN_TEXTURE_PX <= side <= MAX_TEXTURE_PX
            or side & (side - 1)):
        raise LookError(
            f"{what}: {files.shown(path)} is {size[0]} x {size[1]} pixels; a look's texture is"
            f" square, its side a power of two from {MIN_TEXTURE_PX} to {MAX_TEXTURE_PX}")
    if mode not in ("RGB", "RGBA"):
        raise LookError(f"{what}: {files.shown(path)} is a PNG of mode {mode}; give an RGB or"
                        " RGBA PNG (8 bits a channel)")
    return data


def outline(look: LookParams) -> dict[str, np.ndarray]:
    """Each part's polygon, (n, 2) as (span, chord) in the table's units, closed (the
    first point repeated at the end), wound counter-clockwise in (chord, span);
    raises LookError naming look.outline."""
    path = morphology.resolve_data_file(look.outline)
    what = f"look.outline: {files.shown(path)}"
    lines = [line for line in files.read_text(path, morphology.MAX_TABLE_BYTES, "look.outline",
                                              LookError).splitlines()
             if line.strip() and not line.lstrip().startswith("#")]
    rows = list(csv.reader(lines))
    if not rows or [cell.strip() for cell in rows[0]] != ["part", "span_m", "chord_m"]:
        raise LookError(f"{what}: the first non-comment line must be part,span_m,chord_m")
    if len(rows) - 1 > MAX_OUTLINE_POINTS:
        raise LookError(f"{what}: at most {MAX_OUTLINE_POINTS} points, this one has"
                        f" {len(rows) - 1}")
    points: dict[str, list[tuple[float, float]]] = {part: [] for part in PARTS}
    for number, row in enumerate(rows[1:], start=2):
        try:
            part, span, chord = (cell.strip() for cell in row)
            point = (float(span), float(chord))
        except ValueError:
            raise LookError(f"{what}: row {number} is not a part (fore or hind) and two"
                            " numbers") from None
        if part not in points or not np.all(np.isfinite(point)):
            raise LookError(f"{what}: row {number}: the part must be fore or hind and the"
                            f" numbers finite, got {','.join(row)}")
        points[part].append(point)
    polygons = {}
    for part, given in points.items():
        polygon = np.array(given, dtype=float).reshape(-1, 2)
        if len(polygon) < 4 or not np.array_equal(polygon[0], polygon[-1]):
            raise LookError(f"{what}: the {part} outline must be closed: at least 3 points,"
                            " then its first point again as its last row")
        if _self_crossing(polygon):
            raise LookError(f"{what}: the {part} outline crosses itself")
        area = _signed_area(polygon[:, ::-1])
        if abs(area) < morphology.MIN_WING_AREA_SHARE * np.ptp(polygon, axis=0).max() ** 2:
            raise LookError(f"{what}: the {part} outline encloses no area")
        polygons[part] = polygon if area > 0 else polygon[::-1]
    return polygons


def _signed_area(polygon: np.ndarray) -> float:
    """Signed area of a closed polygon (n, 2), positive counter-clockwise."""
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def _self_crossing(polygon: np.ndarray) -> bool:
    """Whether two edges of a closed polygon that share no point cross."""
    a, b = polygon[:-1], polygon[1:]
    n = len(a)

    def side(p, q, r):  # sign of the turn p -> q -> r, for every pair of edges
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # the last edge meets the first
    i, j = i[keep], j[keep]
    crosses = ((side(a[i], b[i], a[j]) * side(a[i], b[i], b[j]) < 0)
               & (side(a[j], b[j], a[i]) * side(a[j], b[j], b[i]) < 0))
    return bool(crosses.any())


def quadrant_box(polygon: np.ndarray) -> tuple[np.ndarray, float]:
    """The square of the table's frame that a part's texture quadrant shows: its
    corner at the quadrant's top left (least span, most chord) and its side, in the
    table's units."""
    low, high = polygon.min(axis=0), polygon.max(axis=0)
    side = (high - low).max() * (1 + 2 * QUADRANT_MARGIN)
    centre = (low + high) / 2
    return np.array([centre[0] - side / 2, centre[1] + side / 2]), side


def texcoords(polygon: np.ndarray, points: np.ndarray, part: str, face: str) -> np.ndarray:
    """Texture coordinates (n, 2), u right and v down from the image's top left (glTF's
    and MuJoCo's convention for a PNG), of points (n, 2) (span, chord) of a part, on
    the quadrant of that part and face (SIDES)."""
    corner, side = quadrant_box(polygon)
    u = (points[:, 0] - corner[0]) / side
    v = (corner[1] - points[:, 1]) / side
    return np.column_stack([(PARTS.index(part) + u) / 2, (SIDES.index(face) + v) / 2])


def triangulate(polygon: np.ndarray) -> np.ndarray:
    """Triangles (m, 3) of a simple closed polygon (n + 1, 2) wound counter-clockwise,
    as indices into its first n points, by ear clipping; each triangle counter-clockwise."""
    points = polygon[:-1]
    left = list(range(len(points)))
    triangles = []
    while len(left) > 3:
        for k in range(len(left)):
            i, j, l = left[k - 1], left[k], left[(k + 1) % len(left)]
            a, b, c = points[i], points[j], points[l]
            if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) <= 0:
                continue  # a reflex or flat corner: not an ear
            others = points[[m for m in left if m not in (i, j, l)]]
            if not _inside_triangle(others, a, b, c).any():
                triangles.append((i, j, l))
                del left[k]
                break
        else:
            raise LookError("a look's outline could not be cut into triangles: it crosses"
                            " itself or doubles back")
    triangles.append(tuple(left))
    return np.array(triangles, dtype=np.int32)


def _inside_triangle(points: np.ndarray, a, b, c) -> np.ndarray:
    def cross(p, q):
        return (q[0] - p[0]) * (points[:, 1] - p[1]) - (q[1] - p[1]) * (points[:, 0] - p[0])
    return (cross(a, b) >= 0) & (cross(b, c) >= 0) & (cross(c, a) >= 0)


@dataclasses.dataclass(frozen=True)
class Sheet:
    """One face of one drawn part of a wing, in the wing's frame."""

    name: str
    """'{part}_{face}', e.g. fore_upper."""
    vertices: np.ndarray
    """(n, 3), m."""
    faces: np.ndarray
    """(m, 3), wound so that the normal points out of the face it shows."""
    texcoords: np.ndarray
    """(n, 2) into the look's texture."""


def wing_sheets(look: LookParams, butterfly: morphology.ButterflyParams, side: int = +1
                ) -> list[Sheet]:
    """The four sheets of a wing's look (side +1 left, -1 right), top to bottom: the
    outline scaled as morphology.wing_outline scales the planform, each sheet
    SHEET_GAP_M from the next about the plate's plane."""
    planform = morphology.read_table(butterfly.planform, ("span_m", "chord_m"))
    scale = butterfly.wing_length_m / np.max(np.hypot(planform[:, 0], planform[:, 1]))
    sheets = []
    for k, (part, polygon) in enumerate(outline(look).items()):
        triangles = triangulate(polygon[:, ::-1])
        points = polygon[:-1]
        for f, face in enumerate(SIDES):
            height = (1.5 - 2 * k - f) * SHEET_GAP_M
            vertices = np.column_stack([points[:, 1] * scale, side * points[:, 0] * scale,
                                        np.full(len(points), height)])
            # counter-clockwise in (chord, span) faces +z on the left wing; the
            # mirror and the underside each turn it over
            faces = triangles if side * (1 if face == "upper" else -1) > 0 else triangles[:, ::-1]
            sheets.append(Sheet(f"{part}_{face}", vertices, np.ascontiguousarray(faces),
                                texcoords(polygon, points, part, face)))
    return sheets
