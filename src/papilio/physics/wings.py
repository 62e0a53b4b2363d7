"""A wing's mass and the air it carries: its inertia (a flat plate's, or a thin membrane's
where MuJoCo rejects the plate's), its area and mean chord, and the added inertia of its
air about its flapping and feathering hinges (papilio.physics.model builds them in)."""

from __future__ import annotations

import mujoco
import numpy as np

from papilio.physics import aero, morphology, strips


WING_THICKNESS_M = 1e-5
"""Membrane thickness given to a wing whose flat-plate inertia MuJoCo rejects, m.
Assumption: the order of a wing membrane's thickness; it changes the moments
by about 3e-8 of themselves."""


def wing_inertia(vertices: np.ndarray, faces: np.ndarray, mass_kg: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The wing's centre of mass and inertia: a flat plate's, or, where rounding
    puts the flat plate's principal moments just past A + B = C (which MuJoCo's
    compiler rejects, as it does for fine wing meshes), a plate WING_THICKNESS_M
    thick."""
    com, inertia = morphology.plate_inertia(vertices, faces, mass_kg)
    probe = mujoco.MjSpec()
    body = probe.worldbody.add_body(mass=mass_kg, explicitinertial=True,
                                    fullinertia=full_inertia(inertia))
    body.add_freejoint()
    try:
        probe.compile()
    except ValueError:
        com, inertia = morphology.plate_inertia(vertices, faces, mass_kg, WING_THICKNESS_M)
    return com, inertia


def full_inertia(inertia: np.ndarray) -> list[float]:
    """MuJoCo's fullinertia (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) of a 3 x 3 tensor."""
    return [inertia[0, 0], inertia[1, 1], inertia[2, 2],
            inertia[0, 1], inertia[0, 2], inertia[1, 2]]


def wing_area_m2(butterfly: morphology.ButterflyParams) -> float:
    """One wing's area, m^2: that of its panel mesh."""
    vertices, faces = morphology.wing_mesh(butterfly)
    return float(morphology.triangle_areas(vertices, faces).sum())


def mean_wing_chord_m(butterfly: morphology.ButterflyParams) -> float:
    """A wing's mean chord, m: its area over its length (the largest distance of
    its outline from the root)."""
    return wing_area_m2(butterfly) / butterfly.wing_length_m


FEATHER_AXIS = np.array([0.0, -1.0, 0.0])
"""The feathering hinge's axis in the wing's frame, through its root: the wing's span axis."""


def flap_axis(side: int) -> np.ndarray:
    """The flapping hinge's axis in the wing's frame (side +1 left, -1 right), through its root."""
    return np.array([float(side), 0.0, 0.0])


def wing_added_inertia(butterfly: morphology.ButterflyParams, params: aero.AeroParams,
                       side: int = +1) -> tuple[float, float]:
    """The air that one wing carries, as its added inertia about its flapping and
    feathering hinges (kg m^2), from params.strips strips across the feathering axis
    (papilio.physics.strips.added_inertia), in the pose of zero joint angles."""
    vertices, faces = morphology.wing_mesh(butterfly, side)
    root = np.zeros(3)
    cut = strips.sheet_strips(vertices, faces, root, FEATHER_AXIS, params.strips)
    rho = params.rho_kg_m3
    return (strips.added_inertia(cut, rho, root, flap_axis(side)),
            strips.added_inertia(cut, rho, root, FEATHER_AXIS))
