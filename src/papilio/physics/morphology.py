"""The butterfly's shape and mass: parameters, planform, panel meshes, inertia.

Everything here is plain numpy and knows nothing of MuJoCo; ``papilio.physics.model``
turns it into an MjSpec. Frames: the body frame has x forward (toward the head),
y to the left, z up. A wing's frame coincides with the body frame when its
flapping and feathering angles are zero and has its origin at the wing root.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import pathlib
from typing import ClassVar, Mapping

import numpy as np

from papilio import files, parameters
from papilio.data import DATA_DIR
from papilio.parameters import param

MAX_WING_RINGS = 100
"""Most radial panel divisions of a wing (butterfly.wing_rings)."""
MAX_BODY_SEGMENTS = 256
"""Most panels around the body (butterfly.body_segments)."""
MAX_TABLE_ROWS = 1000
"""Most data rows of a planform, body-profile or keyframe table."""
MAX_TABLE_BYTES = 1_000_000
"""Largest table file, bytes."""
MIN_WING_AREA_SHARE = 1e-3
"""Least area of a wing's outline, as a share of its length squared (the paper's wing
is 0.6: 18.2 cm^2 for 5.5 cm)."""
MAX_PANELS = 20_000
"""Most aerodynamic panels of a butterfly, wings and body together (the
aerodynamics' cost per step grows with them: the paper model has 228)."""


class MorphologyError(ValueError):
    """A morphology parameter or data file is invalid; the message names it."""


@dataclasses.dataclass(frozen=True)
class ButterflyParams:
    """A butterfly of three rigid bodies: the body and one flat plate per wing.

    Angles are in radians; the ``*_deg`` helpers in ``papilio.config.schema`` take
    degrees at the edges.
    """

    SECTION: ClassVar[str] = "butterfly"
    """Its config section."""

    body_mass_kg: float = param(0.266e-3, unit="kg", bounds="[1e-9, 1e6]", source="Ooe et al.",
                                doc="Mass of head, thorax and abdomen together.")
    wing_mass_kg: float = param(0.0265e-3, unit="kg", bounds="[1e-9, 1e6]", source="Ooe et al.",
                                doc="Mass of one wing (fore + hind).")
    wing_length_m: float = param(0.055, unit="m", bounds="[1e-4, 1e3]", source="Ooe et al.",
                                 doc="Largest root-to-outline distance of one wing.")
    body_length_m: float = param(0.030, unit="m", bounds="[1e-4, 1e3]",
                                 source="Assumption: a typical P. xuthus",
                                 doc="Head-to-abdomen length.")
    flap_range_rad: tuple[float, float] = param(
        (math.radians(-75.0), math.radians(90.0)), unit="rad", degrees=True,
        bounds="[-180, 180]", source="Ooe et al.",
        doc="Flapping joint range [low, high]; positive raises the wing.")
    feather_range_rad: tuple[float, float] = param(
        (math.radians(-5.0), math.radians(20.0)), unit="rad", degrees=True,
        bounds="[-90, 90]", source="Ooe et al.",
        doc="Feathering joint range [low, high]; positive lifts the leading edge.")
    hinge_pos_m: tuple[float, float, float] = param(
        (0.0, 0.0028, 0.0010), unit="m", bounds="[-1e3, 1e3]",
        source="Assumption: on the thorax's side, slightly dorsal",
        doc="Left wing root in the body frame (the right one mirrors y).")
    planform: str = param("planform_papilio_xuthus.csv", unit="", source="see the file",
                          doc="Wing outline CSV: a file in papilio/data or a path.")
    body_profile: str = param("body_papilio_xuthus.csv", unit="", source="see the file",
                              doc="Body profile CSV: a file in papilio/data or a path.")
    wing_rings: int = param(2, unit="", bounds=f"[1, {MAX_WING_RINGS}]",
                            source="Assumption (panel resolution)",
                            doc="Radial panel divisions of the wing mesh.")
    body_segments: int = param(6, unit="", bounds=f"[3, {MAX_BODY_SEGMENTS}]",
                               source="Assumption (panel resolution)",
                               doc="Panels around the body's circumference.")
    abdomen_mass_kg: float = param(
        0.0, unit="kg", bounds="[0, inf)",
        source="Ooe et al.: none (head, thorax and abdomen one rigid body)",
        doc="Mass of the abdomen, part of body_mass_kg, on a pitch hinge behind the thorax;"
            " 0: no abdomen joint, the body one rigid piece.")
    abdomen_hinge_m: float = param(
        -0.004, unit="m", bounds="(-inf, inf)",
        source="Assumption: the thorax's rear end in papilio's schematic P. xuthus profile"
               " (body_papilio_xuthus.csv, at 30 mm of body), where fdcl-gwu/FWUAV's monarch"
               " model hinges its abdomen",
        doc="Where the abdomen hinges on the body's long axis (x, forward positive, from the"
            " wing hinges' station, at body_length_m); strictly between the body's tips.")
    abdomen_range_rad: tuple[float, float] = param(
        (math.radians(-30.0), math.radians(30.0)), unit="rad", degrees=True,
        bounds="[-90, 90]",
        source="Assumption: twice a monarch's abdomen swing of 13.8 deg about its mean"
               " (fdcl-gwu/FWUAV, fits to motion capture)",
        doc="The abdomen hinge's range [low, high] about its straight pose; positive raises"
            " the tail.")

    def validate(self) -> None:
        """Raise MorphologyError naming the first invalid field."""
        parameters.check(self, self.SECTION, MorphologyError)
        for name in ("flap_range", "feather_range", "abdomen_range"):
            lo, hi = np.degrees(getattr(self, f"{name}_rad"))
            if not lo < hi:
                raise MorphologyError(f"butterfly.{name}_deg must be [low, high] with low <"
                                      f" high, got [{lo:.6g}, {hi:.6g}]")
        if self.has_abdomen and not self.abdomen_mass_kg < self.body_mass_kg:
            raise MorphologyError(
                f"butterfly.abdomen_mass_kg must be in (0, butterfly.body_mass_kg ="
                f" {self.body_mass_kg:g} kg): the abdomen is part of the body, got"
                f" {self.abdomen_mass_kg:g}")
        wing, body = panel_counts(self)
        if 2 * wing + body > MAX_PANELS:
            raise MorphologyError(
                f"butterfly.wing_rings = {self.wing_rings} and butterfly.body_segments ="
                f" {self.body_segments} give {2 * wing + body:,} panels ({wing:,} per wing from"
                f" butterfly.planform, {body:,} on the body from butterfly.body_profile); at"
                f" most {MAX_PANELS:,}: lower them")

    @property
    def total_mass_kg(self) -> float:
        return self.body_mass_kg + 2 * self.wing_mass_kg

    @property
    def has_abdomen(self) -> bool:
        """Whether the abdomen is a body of its own on its hinge."""
        return self.abdomen_mass_kg > 0


def panel_counts(params: ButterflyParams) -> tuple[int, int]:
    """Panels of one wing and of the body, from the tables' sizes alone."""
    outline = read_table(params.planform, ("span_m", "chord_m"))
    profile = read_table(params.body_profile, ("axial_m", "radius_m"))
    wing = (len(outline) - 1) * (2 * params.wing_rings - 1)
    rings = max(0, len(profile) - 2)  # the profile's points between its two tips
    if params.has_abdomen:
        # split_body_meshes: each part gets a ring at the cut (and a disc to close it);
        # a profile point exactly at the cut is replaced by them
        scale = params.body_length_m / (profile[0, 0] - profile[-1, 0])
        at_cut = int(np.sum(profile[:, 0] * scale == params.abdomen_hinge_m))
        rings += 2 - at_cut
    body = 2 * params.body_segments * rings
    return wing, body


PRESETS: Mapping[str, ButterflyParams] = {
    # Ooe, Suzuki, Yamamoto, Furukawa: the swallowtail model of the paper.
    "ooe2009": ButterflyParams(),
}


def preset(name: str) -> ButterflyParams:
    """The named preset; raises MorphologyError listing the known names."""
    try:
        return PRESETS[name]
    except KeyError:
        raise MorphologyError(
            f"unknown preset {name!r}; choose one of: {', '.join(sorted(PRESETS))}") from None


def resolve_data_file(name: str) -> pathlib.Path:
    """A data file by bare name (papilio/data) or by path."""
    path = pathlib.Path(name)
    if not path.is_absolute() and not path.exists():
        path = DATA_DIR / name
    return path


def read_table(name: str, columns: tuple[str, ...]) -> np.ndarray:
    """Read a CSV with '#' comment lines and the given header; (n, len(columns))."""
    path = resolve_data_file(name)
    lines = [line for line in files.read_text(path, MAX_TABLE_BYTES, "table",
                                              MorphologyError).splitlines()
             if line.strip() and not line.lstrip().startswith("#")]
    try:
        rows = list(csv.reader(lines))
    except csv.Error as error:
        raise MorphologyError(f"{path}: {error}") from None
    if not rows or tuple(cell.strip() for cell in rows[0]) != columns:
        raise MorphologyError(f"{path}: the first non-comment line must be {','.join(columns)}")
    if len(rows) - 1 > MAX_TABLE_ROWS:
        raise MorphologyError(f"{path}: a table may hold at most {MAX_TABLE_ROWS} rows, this"
                              f" one has {len(rows) - 1}")
    try:
        table = np.array([[float(cell) for cell in row] for row in rows[1:]], dtype=float)
    except ValueError as error:
        raise MorphologyError(f"{path}: {error}") from None
    if table.ndim != 2 or table.shape[1] != len(columns) or not np.all(np.isfinite(table)):
        raise MorphologyError(f"{path}: every row needs {len(columns)} finite numbers")
    return table


# ------------------------------------------------------------------ wing


def wing_outline(params: ButterflyParams) -> np.ndarray:
    """The wing outline in the left wing's frame: (n, 2) as (x chord, y span), m.

    Scaled so that the largest distance from the root is ``wing_length_m``.
    """
    table = read_table(params.planform, ("span_m", "chord_m"))
    span, chord = table[:, 0], table[:, 1]
    if len(table) < 3:
        raise MorphologyError(f"{params.planform}: an outline needs at least 3 points")
    angle = np.arctan2(chord, span)
    if np.any(np.diff(angle) >= 0) or np.any(span < 0):
        raise MorphologyError(
            f"{params.planform}: the outline must be star-shaped about the root: span >= 0"
            " and atan2(chord, span) strictly decreasing from one point to the next")
    scale = params.wing_length_m / np.max(np.hypot(span, chord))
    outline = np.column_stack([chord, span]) * scale
    x, y = outline[:, 0], outline[:, 1]
    area = 0.5 * abs(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))  # the fan from the root
    if not area >= MIN_WING_AREA_SHARE * params.wing_length_m**2:
        raise MorphologyError(
            f"{params.planform}: the outline encloses {area:.3g} m^2, less than"
            f" {MIN_WING_AREA_SHARE:g} of the wing length squared: not a wing")
    return outline


def wing_mesh(params: ButterflyParams, side: int = +1) -> tuple[np.ndarray, np.ndarray]:
    """The flat panel mesh of one wing in its own frame (z = 0 plane).

    The outline is star-shaped about the root, so the wing is a fan of sectors
    from the root; each sector is cut into ``wing_rings`` bands by copies of
    the outline scaled about the root. side is +1 for the left wing, -1 for the
    right (y mirrored). Faces are wound so that their normals point up (+z).

    Returns:
      vertices (nv, 3) in m and faces (nf, 3) vertex indices; the mesh is open,
      so the aerodynamics treats every face as a two-sided panel.
    """
    outline = wing_outline(params)
    rings = params.wing_rings
    npoint = len(outline)
    vertices = [np.zeros(3)]  # the root
    for ring in range(1, rings + 1):
        for x, y in outline * (ring / rings):
            vertices.append(np.array([x, y, 0.0]))
    vertices = np.array(vertices)

    def index(ring: int, point: int) -> int:
        return 0 if ring == 0 else 1 + (ring - 1) * npoint + point

    faces = []
    for point in range(npoint - 1):
        # going from point to point + 1 turns counter-clockwise seen from +z
        # in (x chord, y span), so (root, point, point + 1) has its normal up
        faces.append((index(0, 0), index(1, point), index(1, point + 1)))
        for ring in range(1, rings):
            a, b = index(ring, point), index(ring, point + 1)
            c, d = index(ring + 1, point), index(ring + 1, point + 1)
            faces.append((a, c, d))
            faces.append((a, d, b))
    faces = np.array(faces, dtype=np.int32)
    if side < 0:
        vertices = vertices * np.array([1.0, -1.0, 1.0])
        faces = faces[:, ::-1].copy()
    return vertices, faces


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area of each face, m^2: (nf,)."""
    p = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def plate_inertia(vertices: np.ndarray, faces: np.ndarray, mass: float,
                  thickness_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass and inertia tensor of a plate of uniform areal density.

    Exact for the triangulated surface: each triangle's second moment is
    area/12 * (sum_i v_i v_i^T + s s^T) with s the sum of its vertices. A
    plate in the z = 0 plane with thickness_m > 0 also has mass t^2/12 of
    second moment across it, which lifts its principal moments off the
    boundary A + B = C of a flat sheet.

    Returns:
      com (3,) in m and the inertia tensor about the com (3, 3) in kg m^2,
      both in the mesh's frame.
    """
    p = vertices[faces]  # (nf, 3, 3)
    area = triangle_areas(vertices, faces)
    density = mass / area.sum()
    s = p.sum(axis=1)
    com = (area[:, None] * s / 3).sum(axis=0) / area.sum()
    second = np.einsum("f,fij->ij", area / 12,
                       np.einsum("fki,fkj->fij", p, p) + np.einsum("fi,fj->fij", s, s))
    second = density * second - mass * np.outer(com, com)  # about the com
    second[2, 2] += mass * thickness_m**2 / 12
    inertia = np.trace(second) * np.eye(3) - second
    return com, inertia


# ------------------------------------------------------------------ body


def body_profile(params: ButterflyParams) -> tuple[np.ndarray, np.ndarray]:
    """The body profile's (axial, radius), m, scaled to body_length_m."""
    table = read_table(params.body_profile, ("axial_m", "radius_m"))
    axial, radius = table[:, 0], table[:, 1]
    if (len(table) < 3 or np.any(np.diff(axial) >= 0) or radius[0] != 0 or radius[-1] != 0
            or np.any(radius[1:-1] <= 0)):
        raise MorphologyError(
            f"{params.body_profile}: axial_m must decrease strictly from head to tail, with"
            " radius_m 0 at the first and last rows and > 0 between")
    scale = params.body_length_m / (axial[0] - axial[-1])
    return axial * scale, radius * scale


def body_mesh(params: ButterflyParams) -> tuple[np.ndarray, np.ndarray]:
    """The closed surface of the body as a mesh of revolution about the x axis.

    Returns:
      vertices (nv, 3) in m in the body frame and faces (nf, 3), wound so that
      normals point outward (the aerodynamics treats each face as one-sided).
    """
    axial, radius = body_profile(params)
    return revolve(axial, radius, params.body_segments)


def split_body_meshes(params: ButterflyParams
                      ) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The body cut at the abdomen's hinge (params.abdomen_hinge_m) into the head and
    thorax, and the abdomen: two closed meshes of revolution in the body frame, each
    closed by a flat disc at the cut (the discs face each other, so their air forces
    nearly cancel while the abdomen is straight)."""
    axial, radius = body_profile(params)
    cut = params.abdomen_hinge_m
    if not axial[-1] < cut < axial[0]:
        raise MorphologyError(
            f"butterfly.abdomen_hinge_m must lie strictly between the body's tips"
            f" ({axial[-1]:.4g} and {axial[0]:.4g} m at body_length_m), got {cut!r}")
    ring = float(np.interp(cut, axial[::-1], radius[::-1]))
    front, back = axial > cut, axial < cut
    thorax = revolve(np.concatenate([axial[front], [cut, cut]]),
                      np.concatenate([radius[front], [ring, 0.0]]), params.body_segments)
    abdomen = revolve(np.concatenate([[cut, cut], axial[back]]),
                       np.concatenate([[0.0, ring], radius[back]]), params.body_segments)
    return thorax, abdomen


def revolve(axial: np.ndarray, radius: np.ndarray, nseg: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """A closed mesh of revolution about x of a profile from tip (radius 0) to tip."""
    theta = 2 * np.pi * np.arange(nseg) / nseg
    vertices = [np.array([axial[0], 0.0, 0.0])]
    for x, r in zip(axial[1:-1], radius[1:-1]):
        for t in theta:
            vertices.append(np.array([x, r * np.cos(t), r * np.sin(t)]))
    vertices.append(np.array([axial[-1], 0.0, 0.0]))
    vertices = np.array(vertices)
    nring = len(axial) - 2
    head, tail = 0, len(vertices) - 1

    def index(ring: int, seg: int) -> int:
        return 1 + ring * nseg + seg % nseg

    faces = []
    for seg in range(nseg):
        faces.append((head, index(0, seg), index(0, seg + 1)))
        for ring in range(nring - 1):
            a, b = index(ring, seg), index(ring, seg + 1)
            c, d = index(ring + 1, seg), index(ring + 1, seg + 1)
            faces.append((a, c, d))
            faces.append((a, d, b))
        faces.append((tail, index(nring - 1, seg + 1), index(nring - 1, seg)))
    return vertices, np.array(faces, dtype=np.int32)
