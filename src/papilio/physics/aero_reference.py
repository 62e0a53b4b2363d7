"""A plain numpy version of the plugin's panel forces (eq. 1 and the
quasi-steady model: lift, drag, rotational force, added mass, on panels or on
strips), independent of the C plugin.

It derives the panels from the model's geoms by its own code (mesh faces,
closedness by counting edges, thin boxes), the strips by integrating each
sheet's chord over its span (papilio.physics.strips) about the span axis that
data's joint axes give, the velocities from MuJoCo's Jacobians rather than from
mj_objectVelocity, and the generalized force as J^T F. Tests hold the plugin to
it; the speed benchmark uses it as the naive Python implementation.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from papilio.physics import strips as sheet_strips
from papilio.physics.coefficients import ZERO_LIFT_BLEND_DEG

THIN_RATIO = 0.1
"""A box whose smallest half-size is at most this times the middle one is a plate."""


@dataclasses.dataclass(frozen=True)
class PanelTable:
    """Panels in their geoms' frames, (n,) arrays or (n, 3)."""

    body: np.ndarray
    geom: np.ndarray
    two_sided: np.ndarray
    area: np.ndarray
    centroid: np.ndarray
    normal: np.ndarray
    chord: np.ndarray
    """(n,) mean chord of the panel's sheet, m: the sheet's area over its longest
    bounding-box side in its geom's frame (0 for faces of closed surfaces)."""


def _mesh_is_closed(faces: np.ndarray) -> bool:
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]),
                    axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return bool(np.all(counts == 2))


def panel_table(model: mujoco.MjModel, bodies: list[int] | None = None) -> PanelTable:
    """The panels of bodies (default: every body that references a plugin)."""
    if bodies is None:
        bodies = [b for b in range(model.nbody) if model.body_plugin[b] >= 0]
    rows = {"body": [], "geom": [], "two_sided": [], "area": [], "centroid": [], "normal": [],
            "chord": []}

    def add(body, geom, two_sided, area, centroid, normal, span):
        n = len(area)
        rows["body"].append(np.full(n, body))
        rows["geom"].append(np.full(n, geom))
        rows["two_sided"].append(np.full(n, two_sided))
        rows["area"].append(area)
        rows["centroid"].append(centroid)
        rows["normal"].append(normal)
        rows["chord"].append(np.full(n, area.sum() / span if two_sided else 0.0))

    for body in bodies:
        start = model.body_geomadr[body]
        for geom in range(start, start + model.body_geomnum[body]):
            if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_MESH:
                mesh = model.geom_dataid[geom]
                v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
                f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
                vertices = model.mesh_vert[v0:v0 + nv].astype(np.float64)
                faces = model.mesh_face[f0:f0 + nf]
                p = vertices[faces]
                cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
                twice = np.linalg.norm(cross, axis=1)
                keep = twice > 0
                span = np.ptp(vertices, axis=0).max()
                add(body, geom, not _mesh_is_closed(faces), 0.5 * twice[keep],
                    p[keep].mean(axis=1), cross[keep] / twice[keep, None], span)
            elif model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_BOX:
                size = model.geom_size[geom]
                order = np.argsort(size, kind="stable")
                thin, a, b = order[0], order[1], order[2]
                if size[thin] <= THIN_RATIO * size[a]:
                    normal = np.zeros((1, 3))
                    normal[0, thin] = 1
                    add(body, geom, True, np.array([4 * size[a] * size[b]]),
                        np.zeros((1, 3)), normal, 2 * size[b])
                else:
                    for axis in range(3):
                        others = [k for k in range(3) if k != axis]
                        area = 4 * size[others[0]] * size[others[1]]
                        for sign in (1.0, -1.0):
                            normal = np.zeros((1, 3))
                            normal[0, axis] = sign
                            add(body, geom, False, np.array([area]),
                                normal * size[axis], normal, 1.0)
    if not rows["area"]:
        return PanelTable(**{k: np.zeros((0, 3)) if k in ("centroid", "normal") else np.zeros(0)
                             for k in rows})
    return PanelTable(body=np.concatenate(rows["body"]).astype(int),
                      geom=np.concatenate(rows["geom"]).astype(int),
                      two_sided=np.concatenate(rows["two_sided"]).astype(bool),
                      area=np.concatenate(rows["area"]),
                      centroid=np.concatenate(rows["centroid"]),
                      normal=np.concatenate(rows["normal"]),
                      chord=np.concatenate(rows["chord"]))


@dataclasses.dataclass(frozen=True)
class ReferenceForces:
    """Per-panel results (world frame) and the generalized force."""

    centroid: np.ndarray
    normal: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    rotational: np.ndarray
    """(n, 3) the rotational force, N (part of force)."""
    added_mass: np.ndarray
    """(n, 3) the added-mass force, N (part of force)."""
    qfrc: np.ndarray

    @property
    def normal_speed(self) -> np.ndarray:
        """(n,) each panel's speed along its normal, v . n, m/s."""
        return np.einsum("ni,ni->n", self.velocity, self.normal)


@dataclasses.dataclass(frozen=True)
class StripTable:
    """The strips of the sheets, in their geoms' frames, (n,) arrays or (n, 3)."""

    body: np.ndarray
    geom: np.ndarray
    area: np.ndarray
    chord: np.ndarray
    """Each strip's chord, area over width, m."""
    offset: np.ndarray
    """Its centroid's distance from the span axis along chordwise, in chords."""
    axis: np.ndarray
    """Where the span axis crosses it, m."""
    centroid: np.ndarray
    normal: np.ndarray
    span: np.ndarray
    chordwise: np.ndarray


def _sheet_geometry(model: mujoco.MjModel, geom: int) -> tuple[np.ndarray, np.ndarray] | None:
    """A sheet geom's vertices and faces in its frame (an open mesh, a thin box's
    plate), or None for a geom that is no sheet."""
    if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = model.geom_dataid[geom]
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        faces = model.mesh_face[f0:f0 + nf]
        if _mesh_is_closed(faces):
            return None
        return model.mesh_vert[v0:v0 + nv].astype(np.float64), faces
    if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_BOX:
        size = model.geom_size[geom]
        thin, a, b = np.argsort(size, kind="stable")
        if size[thin] > THIN_RATIO * size[a]:
            return None
        corners = np.zeros((4, 3))
        corners[:, a] = size[a] * np.array([-1, 1, 1, -1])
        corners[:, b] = size[b] * np.array([-1, -1, 1, 1])
        return corners, np.array([[0, 1, 2], [0, 2, 3]])
    return None


def strip_table(model: mujoco.MjModel, data: mujoco.MjData, nstrip: int,
                bodies: list[int] | None = None) -> StripTable:
    """The strips of every sheet of bodies (default: every body that references a
    plugin): nstrip bands of the sheet along its span axis, the axis of its body's
    last hinge (data.xaxis, data.xanchor: data's kinematics must be current), else
    the major axis of its area through the area's centroid."""
    if bodies is None:
        bodies = [b for b in range(model.nbody) if model.body_plugin[b] >= 0]
    rows = []
    for body in bodies:
        hinges = [j for j in range(model.body_jntadr[body],
                                   model.body_jntadr[body] + model.body_jntnum[body])
                  if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
        for geom in range(model.body_geomadr[body],
                          model.body_geomadr[body] + model.body_geomnum[body]):
            sheet = _sheet_geometry(model, geom)
            if sheet is None:
                continue
            vertices, faces = sheet
            origin, span = sheet_strips.area_axis(vertices, faces)
            if hinges:
                R = data.geom_xmat[geom].reshape(3, 3)
                axis = R.T @ data.xaxis[hinges[-1]]
                normal = sheet_strips.sheet_normal(vertices, faces)
                if np.linalg.norm(axis - (axis @ normal) * normal) >= 0.1:
                    origin = R.T @ (data.xanchor[hinges[-1]] - data.geom_xpos[geom])
                    span = axis
            cut = sheet_strips.sheet_strips(vertices, faces, origin, span, nstrip)
            n = len(cut.area)
            rows.append(dict(body=np.full(n, body), geom=np.full(n, geom), area=cut.area,
                             chord=cut.chord, offset=cut.offset, axis=cut.axis,
                             centroid=cut.centroid, normal=np.tile(cut.normal, (n, 1)),
                             span=np.tile(cut.span, (n, 1)),
                             chordwise=np.tile(cut.chordwise, (n, 1))))
    if not rows:
        raise ValueError("no body of bodies carries a sheet (an open mesh or a thin box)")
    return StripTable(**{key: np.concatenate([row[key] for row in rows])
                         for key in rows[0]})


def lift_coefficient(angle_deg, coefficients=(0.225, 1.58, 2.13, 7.20)):
    """C_L = l0 + l1 sin(l2 a - l3) at angles of attack angle_deg (degrees, in [0, 90]),
    blended to zero at 0 deg within ZERO_LIFT_BLEND_DEG as the plugin flies it."""
    l0, l1, l2, l3 = coefficients
    angle = np.asarray(angle_deg, dtype=float)
    lift0 = l0 + l1 * np.sin(np.radians(-l3))
    blend = lift0 * np.clip(1.0 - angle / ZERO_LIFT_BLEND_DEG, 0.0, 1.0)
    return l0 + l1 * np.sin(np.radians(l2 * angle - l3)) - blend


def drag_coefficient(angle_deg, coefficients=(1.92, 1.55, 2.04, 9.82)):
    """C_D = d0 - d1 cos(d2 a - d3) at angles of attack angle_deg (degrees)."""
    d0, d1, d2, d3 = coefficients
    return d0 - d1 * np.cos(np.radians(d2 * np.asarray(angle_deg) - d3))


def _quasisteady(velocity: np.ndarray, normal: np.ndarray, area: np.ndarray, rho: float,
                 lift: tuple, drag: tuple) -> np.ndarray:
    """Translational lift and drag on sheet panels, (n, 3) N, written from the
    geometry of the angle of attack (the plugin tabulates the coefficients)."""
    speed = np.linalg.norm(velocity, axis=1)
    moving = speed > 0
    direction = np.divide(velocity, speed[:, None], out=np.zeros_like(velocity),
                          where=moving[:, None])
    v_n = np.einsum("ni,ni->n", velocity, normal)
    angle = np.degrees(np.arcsin(np.clip(np.abs(v_n) / np.where(moving, speed, 1), 0, 1)))
    q = 0.5 * rho * area * speed**2
    # lift: the part of -sign(v_n) n across the flow, made a unit vector
    across = -np.sign(v_n)[:, None] * (normal - np.einsum("ni,ni->n", normal, direction)[:, None]
                                       * direction)
    length = np.linalg.norm(across, axis=1)
    has_lift = moving & (v_n != 0) & (length > 1e-12)
    lift_direction = np.divide(across, length[:, None], out=np.zeros_like(across),
                               where=has_lift[:, None])
    return q[:, None] * (lift_coefficient(angle, lift)[:, None] * lift_direction
                         - drag_coefficient(angle, drag)[:, None] * direction)


def _rotational(velocity: np.ndarray, normal: np.ndarray, omega: np.ndarray, area: np.ndarray,
                chord: np.ndarray, rho: float, crot: float) -> np.ndarray:
    """The rotational force on sheet panels, (n, 3) N: C_rot rho c dA |v| times the
    rate at which the rotation raises the angle of attack (omega about the
    in-plane axis e = n x v / |n x v| across the flow), along the normal, on
    the side the translational force pushes the plate to."""
    axis = np.cross(normal, velocity)
    length = np.linalg.norm(axis, axis=1)
    speed = np.linalg.norm(velocity, axis=1)
    turning = length > 1e-12 * speed
    axis = np.divide(axis, length[:, None], out=np.zeros_like(axis), where=turning[:, None])
    rate = np.einsum("ni,ni->n", omega, axis)  # d(angle of attack)/dt times sign(v . n)
    return (-crot * rho * chord * area * speed * rate)[:, None] * normal


def _rotation_matrix(vector: np.ndarray) -> np.ndarray:
    """The rotation by the rotation vector (rad), as the matrix exponential of its
    cross-product matrix (a power series, independent of the plugin's Rodrigues)."""
    cross = np.array([[0, -vector[2], vector[1]], [vector[2], 0, -vector[0]],
                      [-vector[1], vector[0], 0]])
    out, term = np.eye(3), np.eye(3)
    for k in range(1, 30):
        term = term @ cross / k
        out = out + term
    return out


def _strip_forces(model: mujoco.MjModel, data: mujoco.MjData, table: StripTable, rho: float,
                  wind, lift: tuple, drag: tuple, rotational: bool, crot: float,
                  added_mass: bool, normal_rate) -> ReferenceForces:
    """The quasi-steady force on every strip: at the velocity of its axis point less
    its part along the span, the rotational force with C_rot = crot (3/4 - x0) /
    (1/2) for the axis x0 chords behind the leading edge (the chordwise side the
    strip moves toward), applied at the strip's centroid."""
    rotation = data.geom_xmat[table.geom].reshape(-1, 3, 3)
    turn = lambda x: np.einsum("nij,nj->ni", rotation, x)  # noqa: E731
    axis = data.geom_xpos[table.geom] + turn(table.axis)
    centroid = data.geom_xpos[table.geom] + turn(table.centroid)
    normal, span, chordwise = turn(table.normal), turn(table.span), turn(table.chordwise)
    n = len(table.area)
    flow, omega, velocity = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    jacobians = []
    for i in range(n):
        mujoco.mj_jac(model, data, jacp, jacr, axis[i], table.body[i])
        flow[i], omega[i] = jacp @ data.qvel - np.asarray(wind), jacr @ data.qvel
        mujoco.mj_jac(model, data, jacp, jacr, centroid[i], table.body[i])
        velocity[i] = jacp @ data.qvel - np.asarray(wind)
        jacobians.append(jacp.copy())
    flow -= np.einsum("ni,ni->n", flow, span)[:, None] * span
    force = _quasisteady(flow, normal, table.area, rho, lift, drag)
    side = np.where(np.einsum("ni,ni->n", flow, chordwise) >= 0, 1.0, -1.0)
    behind = 0.5 + side * table.offset  # the axis, in chords behind the leading edge
    rotation_force = (_rotational(flow, normal, omega, table.area, table.chord, rho,
                                  crot * (0.75 - behind) / 0.5)
                      if rotational else np.zeros((n, 3)))
    rate = np.zeros(n) if normal_rate is None else np.asarray(normal_rate)
    added_force = ((-0.25 * np.pi * rho * table.chord * table.area * rate)[:, None] * normal
                   if added_mass else np.zeros((n, 3)))
    force = force + rotation_force + added_force
    qfrc = sum((jac.T @ f for jac, f in zip(jacobians, force)), np.zeros(model.nv))
    return ReferenceForces(centroid=centroid, normal=normal, velocity=velocity, force=force,
                           rotational=rotation_force, added_mass=added_force, qfrc=qfrc)


def _in_geom_order(parts: list[tuple[np.ndarray, ReferenceForces]]) -> ReferenceForces:
    """Rows of several ReferenceForces, each with its rows' geoms, in geom order
    (the plugin's), and their generalized forces summed."""
    order = np.argsort(np.concatenate([geom for geom, _ in parts]), kind="stable")
    fields = ("centroid", "normal", "velocity", "force", "rotational", "added_mass")
    merged = {name: np.concatenate([getattr(part, name) for _, part in parts])[order]
              for name in fields}
    return ReferenceForces(**merged, qfrc=sum(part.qfrc for _, part in parts))


def forces(model: mujoco.MjModel, data: mujoco.MjData, table: PanelTable,
           rho: float = 1.28, cd: float = 2.2, wind=(0.0, 0.0, 0.0), force_model: str = "eq1",
           lift=(0.225, 1.58, 2.13, 7.20), drag=(1.92, 1.55, 2.04, 9.82),
           rotational: bool = False, crot: float = 0.5 * np.pi, added_mass: bool = False,
           normal_rate=None, chord: float = 0.0, back_s: float = 0.0,
           strips: StripTable | None = None) -> ReferenceForces:
    """The force of force_model (eq1 or quasisteady) on every panel for data's
    state; data's kinematics must be current (mj_forward or the position and
    velocity stages). quasisteady acts on sheets; faces of closed surfaces keep
    eq. 1. With added_mass, normal_rate gives each panel's dv_n/dt (m/s^2; by
    default 0); chord > 0 replaces every sheet's own mean chord. back_s > 0 (s)
    moves every body back along its velocity first: its origin by back_s times
    its linear velocity and its frame turned by back_s times its angular one
    (the plugin's pose "midpoint" with back_s half the time step).

    With strips (quasisteady, back_s 0), the sheets' panels give way to those strips:
    the rows are table's faces of closed surfaces and the strips, in geom order,
    and normal_rate is each strip's dv_n/dt at its centroid."""
    if strips is not None:
        if force_model != "quasisteady" or back_s > 0:
            raise ValueError("strips are quasisteady's, on the step's pose")
        closed = PanelTable(**{field.name: getattr(table, field.name)[~table.two_sided]
                               for field in dataclasses.fields(PanelTable)})
        faces = forces(model, data, closed, rho, cd, wind, force_model)
        cut = _strip_forces(model, data, strips, rho, wind, lift, drag, rotational, crot,
                            added_mass, normal_rate)
        return _in_geom_order([(closed.geom, faces), (strips.geom, cut)])
    rotation = data.geom_xmat[table.geom].reshape(-1, 3, 3)
    centroid = data.geom_xpos[table.geom] + np.einsum("nij,nj->ni", rotation, table.centroid)
    normal = np.einsum("nij,nj->ni", rotation, table.normal)
    qfrc = np.zeros(model.nv)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    if back_s > 0:
        for body in np.unique(table.body):
            rows = table.body == body
            origin = data.xpos[body]
            mujoco.mj_jac(model, data, jacp, jacr, origin, body)
            turn = _rotation_matrix(-back_s * (jacr @ data.qvel))
            centroid[rows] = (origin - back_s * (jacp @ data.qvel)
                              + (centroid[rows] - origin) @ turn.T)
            normal[rows] = normal[rows] @ turn.T
    velocity = np.zeros_like(centroid)
    force = np.zeros_like(centroid)
    rotation_force, added_force = np.zeros_like(centroid), np.zeros_like(centroid)
    chords = np.where(table.two_sided, chord, 0.0) if chord > 0 else table.chord
    normal_rate = np.zeros(len(table.area)) if normal_rate is None else np.asarray(normal_rate)
    for body in np.unique(table.body):
        rows = table.body == body
        mujoco.mj_jac(model, data, jacp, jacr, data.xpos[body], body)
        v_origin, omega = jacp @ data.qvel, jacr @ data.qvel
        origin = data.xpos[body] - back_s * v_origin
        arm = centroid[rows] - origin
        velocity[rows] = v_origin + np.cross(omega, arm) - np.asarray(wind)
        v_n = np.einsum("ni,ni->n", velocity[rows], normal[rows])
        pushes = table.two_sided[rows] | (v_n > 0)
        scale = np.where(pushes, -0.5 * rho * cd * table.area[rows] * np.abs(v_n) * v_n, 0.0)
        force[rows] = scale[:, None] * normal[rows]
        if force_model == "quasisteady":
            sheets = np.flatnonzero(rows)[table.two_sided[rows]]
            force[sheets] = _quasisteady(velocity[sheets], normal[sheets], table.area[sheets],
                                         rho, lift, drag)
            if rotational:
                rotation_force[sheets] = _rotational(
                    velocity[sheets], normal[sheets], np.broadcast_to(omega, (len(sheets), 3)),
                    table.area[sheets], chords[sheets], rho, crot)
            if added_mass:  # -(pi/4) rho c^2 per unit span: -(pi/4) rho c dA per panel
                added_force[sheets] = (-0.25 * np.pi * rho * chords[sheets] * table.area[sheets]
                                       * normal_rate[sheets])[:, None] * normal[sheets]
            force[sheets] += rotation_force[sheets] + added_force[sheets]
        total = force[rows].sum(axis=0)
        torque = np.cross(arm, force[rows]).sum(axis=0)
        qfrc += jacp.T @ total + jacr.T @ torque
    return ReferenceForces(centroid=centroid, normal=normal, velocity=velocity, force=force,
                           rotational=rotation_force, added_mass=added_force, qfrc=qfrc)
