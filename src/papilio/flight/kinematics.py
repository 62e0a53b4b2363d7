"""The body's attitude, quaternion maths for batches of states, and the hinge
servos' mechanical power."""

from __future__ import annotations

import mujoco
import numpy as np

def body_pitch(quat: np.ndarray) -> np.ndarray:
    """Nose-up pitch of bodies with orientation quat (..., 4) (w, x, y, z): the
    elevation of the body's x axis above the horizontal, rad."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    nose_x, nose_y, nose_z = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)
    return np.arctan2(nose_z, np.hypot(nose_x, nose_y))


def body_roll(quat: np.ndarray) -> np.ndarray:
    """Roll (bank) of bodies with orientation quat (..., 4) (w, x, y, z), right wing
    down positive: the angle about the body's x axis, atan2 of the heights of its
    left (y) and up (z) axes, rad."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return np.arctan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (np.cross costs more than the physics at this size)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def conjugate(quat: np.ndarray) -> np.ndarray:
    """The inverse rotations of unit quaternions quat (..., 4) (w, x, y, z)."""
    return quat * np.array([1.0, -1.0, -1.0, -1.0])


def rotate(quat: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """Rotate vectors (3,) or (..., 3) by unit quaternions quat (..., 4) (w, x, y, z)."""
    u = quat[..., 1:]
    t = 2 * cross(u, np.broadcast_to(vector, u.shape))
    return vector + quat[..., :1] * t + cross(u, t)


def rotate_unnormalised(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """q v q* for any quaternion q (a quadratic form in q; equals R(q) v when |q| = 1)."""
    w, x, y, z = q
    matrix = np.array([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])
    return matrix @ v


class CentreOfMass:
    """A free body's centre of mass, and its velocity, from the free joint's qpos
    (..., 7+) and qvel (..., 6+): its frame origin plus R(q) ipos."""

    def __init__(self, ipos: np.ndarray):
        self.ipos = np.array(ipos, dtype=float)
        """The centre of mass in the body frame, m."""
        self._com_forms = self._quadratic_forms(self.ipos)
        # rows x and z of the rotation matrix: the forms of its columns R e_j
        self._rotation_forms = np.concatenate([self._quadratic_forms(axis)
                                               for axis in np.eye(3)], axis=1)
        # the body-frame arm's velocity w x ipos as a matrix product w @ arm_cross
        self._arm_cross = cross(np.eye(3), self.ipos)

    def position(self, qpos: np.ndarray) -> np.ndarray:
        """(..., 3) the centre of mass of bodies at qpos (..., 7+), world frame, m."""
        return qpos[..., 0:3] + rotate(qpos[..., 3:7], self.ipos)

    def velocity(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        # free joint: linear velocity of the frame origin (world), angular in
        # the body frame; the com moves with v + w x (R ipos)
        arm = rotate(qpos[..., 3:7], self.ipos)
        omega = rotate(qpos[..., 3:7], qvel[..., 3:6])
        return qvel[..., 0:3] + cross(omega, arm)

    def velocity_xz(self, qpos: np.ndarray, qvel: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """x and z of the centre of mass's velocity of m flights, (m,) each, m/s: the
        controller's inputs, cheaper than velocity for a few flights (its
        value to rounding): v + R (w_body x ipos), R's rows as quadratic forms."""
        quat = qpos[:, 3:7]
        rows = np.einsum("njkl,nl->nkj", (quat @ self._rotation_forms).reshape(
            len(quat), 3, 2, 4), quat)
        velocity = np.einsum("nkj,nj->nk", rows, qvel[:, 3:6] @ self._arm_cross)
        return qvel[:, 0] + velocity[:, 0], qvel[:, 2] + velocity[:, 1]

    def xz(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x and z of the body's centre of mass, the two the flight checks every step.

        For a unit quaternion q, (R(q) ipos)_i = q^T A_i q with A_i a constant
        4 x 4 matrix, so both come from one matrix product (cheaper here than a
        rotation written out element by element).
        """
        quat = qpos[..., 3:7]
        quadratic = (quat @ self._com_forms).reshape(*quat.shape[:-1], 2, 4)
        offset = np.einsum("...ij,...j->...i", quadratic, quat)
        return qpos[..., 0] + offset[..., 0], qpos[..., 2] + offset[..., 1]

    @staticmethod
    def _quadratic_forms(vector: np.ndarray) -> np.ndarray:
        """(4, 8): the matrices A_x and A_z side by side, (R(q) v)_i = q^T A_i q."""
        forms = np.zeros((2, 4, 4))
        basis = np.eye(4)
        for a in range(4):
            for b in range(4):  # polarise: q^T A q = R(q) v for unit q, symmetric A
                q_sum = basis[a] + basis[b]
                q_diff = basis[a] - basis[b]
                value = (rotate_unnormalised(q_sum, vector)
                         - rotate_unnormalised(q_diff, vector)) / 4
                forms[:, a, b] = value[[0, 2]]
        return np.concatenate([forms[0], forms[1]], axis=1)


def servo_power(model: mujoco.MjModel, actuator_force: np.ndarray,
                qvel: np.ndarray) -> np.ndarray:
    """Mechanical power of the hinge servos in each step: positive and net, W.

    A servo is a position actuator (force F = kp (ctrl - q), computed at the state
    the step starts from) plus the joint's damping D, which MuJoCo's Euler
    integrator applies at the velocity v the step ends with. The joint moves by
    dt v in the step, so P = (gear F - D v) v per servo is exactly the work of
    the step over dt. Positive: the sum over the servos of max(P, 0), as if no
    negative work were stored elastically; net: the sum of P.

    Args:
      model: the model (its actuators act on hinge joints).
      actuator_force: (..., nu) MjData.actuator_force recorded after each step.
      qvel: (..., nv) MjData.qvel recorded after each step.

    Returns:
      (..., 2) positive and net power, W.
    """
    dof = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    velocity = qvel[..., dof]
    power = (model.actuator_gear[:, 0] * actuator_force
             - model.dof_damping[dof] * velocity) * velocity
    return np.stack([np.maximum(power, 0.0).sum(axis=-1), power.sum(axis=-1)], axis=-1)
