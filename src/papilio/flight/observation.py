"""What a controller sees of a batch of flights: the one builder of a
signals.Observation, for the Python path's flights and the gymnasium env.

The compiled drive builds the same observation in C (papilio.drive's control());
the tests that fly both paths to the same bits hold the two to each other.
"""

from __future__ import annotations

import numpy as np

from papilio.control import signals
from papilio.flight import kinematics
from papilio.physics.model import ButterflyModel


def observe(butterfly: ButterflyModel, qpos: np.ndarray, *, time_s: float,
            flights: np.ndarray, altitude_m: np.ndarray, flap_state: np.ndarray,
            qvel: np.ndarray | None = None,
            velocity_xz: tuple[np.ndarray, np.ndarray] | None = None,
            com_m: np.ndarray | None = None,
            target_m: np.ndarray | None = None) -> signals.Observation:
    """The observation of n flights.

    Args:
      butterfly: the model the flights fly (its flapping joints).
      qpos: (n, nq) the flights' positions.
      time_s: simulation time, s.
      flights: (n,) which flights of the batch these are.
      altitude_m: (n,) centre-of-mass height above the start, m.
      flap_state: (n,) +1 while the wings go up, -1 while they go down.
      qvel: (n, nv) their velocities, for a controller that observes rates; with
        velocity_xz, the centre of mass's (forward, vertical) velocity, m/s.
      com_m, target_m: (n, 3) the centre of mass and the course's next point,
        relative to the start (world frame, m), for a controller that steers to it.
    """
    rates = {}
    if target_m is not None:
        seen = kinematics.rotate(kinematics.conjugate(qpos[:, 3:7]), target_m - com_m)
        distance = np.linalg.norm(seen, axis=1)
        direction = seen / np.maximum(distance, 1e-12)[:, None]
        rates.update(target_forward=direction[:, 0], target_left=direction[:, 1],
                     target_up=direction[:, 2], target_distance_m=distance)
    if qvel is not None:
        forward, vertical = velocity_xz
        # the free joint's angular velocity is in the body frame, whose y axis
        # points left: nose up is a negative rotation about it
        rates.update(forward_velocity_m_s=forward, vertical_velocity_m_s=vertical,
                     pitch_rate_rad_s=-qvel[:, 4], roll_rate_rad_s=qvel[:, 3],
                     yaw_rate_rad_s=qvel[:, 5])
    return signals.Observation(
        time_s=time_s,
        flight=flights,
        pitch_rad=kinematics.body_pitch(qpos[:, 3:7]),
        roll_rad=kinematics.body_roll(qpos[:, 3:7]),
        altitude_m=altitude_m,
        flap_rad=qpos[:, butterfly.flap_qpos[0]],
        flap_right_rad=qpos[:, butterfly.flap_qpos[1]],
        flap_state=flap_state,
        **rates)
