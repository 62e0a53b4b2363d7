"""The drawn body: a head with eyes and antennae, a thorax and a segmented abdomen.

Visual only: papilio.physics.model puts these meshes on bodies welded to the body
(and to the abdomen, where it has a hinge), which carry neither mass nor
aerodynamic panels; the body's own mesh of revolution (morphology.body_mesh)
stays the physics'. Proportions are set on the body profile, scaled to
butterfly.body_length_m (assumption: the look of P. xuthus in field guides, a
round head a fifth of the thorax's length, antennae about 0.6 of the body with
clubbed tips, seven abdominal segments, black above and yellow at the sides).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from papilio.physics import morphology

BLACK = (0.08, 0.07, 0.06, 1.0)
"""Head, thorax, antennae and the abdomen's back, sRGB and alpha."""
EYE = (0.22, 0.18, 0.10, 1.0)
"""The compound eyes: dark olive brown."""
SIDE = (0.86, 0.74, 0.32, 1.0)
"""The abdomen's yellow sides and belly."""
ABDOMEN_SEGMENTS = 7
ANTENNA_SHARE = 0.6
"""An antenna's length as a share of the body's."""
SEGMENTS_AROUND = 16
"""Facets around each drawn part."""


@dataclasses.dataclass(frozen=True)
class Part:
    """One drawn piece of the body, in the body frame."""

    name: str
    vertices: np.ndarray
    """(n, 3), m."""
    faces: np.ndarray
    """(m, 3), wound outward."""
    rgba: tuple[float, float, float, float]


def _shell(axial, radius, theta0=0.0, theta1=2 * np.pi) -> tuple[np.ndarray, np.ndarray]:
    """A surface of revolution about x, its rings from +x toward -x (a full turn closed,
    else a strip from theta0 to theta1 measured from +y toward +z); rings of radius 0
    are single points."""
    full = np.isclose(theta1 - theta0, 2 * np.pi)
    count = SEGMENTS_AROUND if full else max(2, round(SEGMENTS_AROUND * (theta1 - theta0)
                                                      / (2 * np.pi)))
    theta = theta0 + (theta1 - theta0) * np.arange(count + (0 if full else 1)) / count
    vertices, rings = [], []
    tiny = 1e-9 * np.max(radius)  # sin(pi) is not quite 0
    for x, r in zip(axial, radius):
        start = len(vertices)
        if r <= tiny:
            vertices.append((x, 0.0, 0.0))
            rings.append([start] * len(theta))
        else:
            vertices += [(x, r * np.cos(t), r * np.sin(t)) for t in theta]
            rings.append(list(range(start, start + len(theta))))
    faces = []
    span = len(theta) if full else len(theta) - 1
    for a, b in zip(rings[:-1], rings[1:]):
        for k in range(span):
            k1 = (k + 1) % len(theta)
            # from the head (+x) toward the tail, counter-clockwise about +x: outward
            for face in ((a[k], b[k], b[k1]), (a[k], b[k1], a[k1])):
                if len(set(face)) == 3:
                    faces.append(face)
    return np.array(vertices), np.array(faces, dtype=np.int32)


def _ellipsoid(centre, radii, rings: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A closed ellipsoid with its axes along the body frame's."""
    angle = np.linspace(0, np.pi, rings + 1)
    vertices, faces = _shell(np.cos(angle), np.sin(angle))
    return vertices * np.asarray(radii) + np.asarray(centre), faces


def _along(vertices: np.ndarray, start, direction) -> np.ndarray:
    """vertices made along +x, turned so that +x points along direction, moved to start."""
    x = np.asarray(direction, float) / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    return vertices @ np.array([x, y, z]) + np.asarray(start)


def head_and_thorax(butterfly: morphology.ButterflyParams, thorax_end_m: float) -> list[Part]:
    """The head, its eyes and antennae, and the thorax back to thorax_end_m on the long
    axis, in the body frame."""
    axial, radius = morphology.body_profile(butterfly)
    length = butterfly.body_length_m
    widest = radius.max()
    head_r = 0.62 * widest
    head = axial[0] - head_r
    parts = [Part("head", *_ellipsoid((head, 0, 0), (head_r, 0.9 * head_r, 0.9 * head_r)),
                  BLACK)]
    for side, name in ((+1, "left"), (-1, "right")):
        eye = _ellipsoid((head + 0.2 * head_r, side * 0.62 * head_r, 0.15 * head_r),
                         np.full(3, 0.5 * head_r))
        parts.append(Part(f"eye_{name}", *eye, EYE))
        base = np.array([head + 0.55 * head_r, side * 0.3 * head_r, 0.7 * head_r])
        direction = np.array([np.cos(0.55), side * 0.35, np.sin(0.55)])  # up and out
        reach = ANTENNA_SHARE * length
        stalk = _shell(np.linspace(reach, 0, 2), np.full(2, 0.004 * length))
        club = _ellipsoid((reach, 0, 0), (0.03 * length, 0.014 * length, 0.014 * length))
        for piece, (vertices, faces) in (("antenna", stalk), ("club", club)):
            parts.append(Part(f"{piece}_{name}", _along(vertices, base, direction), faces,
                              BLACK))
    neck = head - 0.8 * head_r
    thorax = np.linspace(0, np.pi, 9)
    middle, half = (neck + thorax_end_m) / 2, (neck - thorax_end_m) / 2
    parts.append(Part("thorax", *_shell(middle + half * np.cos(thorax),
                                        1.04 * widest * np.sin(thorax)), BLACK))
    return parts


def abdomen(butterfly: morphology.ButterflyParams, start_m: float) -> list[Part]:
    """The abdomen from start_m on the long axis to the tail's tip, ABDOMEN_SEGMENTS
    rings each swelling a little between its joints, black above and yellow below the
    sides, in the body frame."""
    axial, radius = morphology.body_profile(butterfly)
    tip = axial[-1]
    joints = np.linspace(start_m, tip, ABDOMEN_SEGMENTS + 1)
    parts = []
    for k, (front, back) in enumerate(zip(joints[:-1], joints[1:])):
        x = np.linspace(front, back, 5)
        r = np.interp(x, axial[::-1], radius[::-1]) * (1.02 + 0.08 * np.sin(
            np.pi * np.linspace(0, 1, 5)))
        if k == ABDOMEN_SEGMENTS - 1:
            r[-1] = 0.0  # the tip
        for name, theta0, theta1, rgba in (("back", -0.15 * np.pi, 1.15 * np.pi, BLACK),
                                           ("belly", 1.15 * np.pi, 1.85 * np.pi, SIDE)):
            parts.append(Part(f"abdomen_{k + 1}_{name}", *_shell(x, r, theta0, theta1), rgba))
    return parts
