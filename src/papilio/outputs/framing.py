"""The framing rule of papilio's cameras: where a camera stands so that the
butterflies stay in the picture at a known size.

`papilio render` (papilio.outputs.video) and `papilio view` (the web page, through
papilio.outputs.viewer) share it. A camera looks from a fixed direction (a View) and
stands at a distance set from the wingspan and the vertical field of view, so
that a wingspan seen square-on at the look-at point spans a chosen share of
the frame's width, or further back where it must to keep every butterfly in
the frame. A following camera looks at the butterflies' centre of mass
averaged over one wingbeat (follow_path).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from papilio.physics import morphology
from papilio.runs import replay


@dataclasses.dataclass(frozen=True)
class View:
    """A camera direction, with MuJoCo's free-camera angles (world z up)."""

    azimuth_deg: float
    """Heading, deg: the camera looks along (cos az, sin az) in the x-y plane."""
    elevation_deg: float
    """Elevation, deg: negative looks down."""

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The camera's forward, right and up unit vectors, (3,) each, world frame."""
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                            math.sin(el)])
        right = np.array([math.sin(az), -math.cos(az), 0.0])
        return forward, right, np.cross(right, forward)


@dataclasses.dataclass(frozen=True)
class Camera:
    """One of papilio's cameras: its direction and how close it stands."""

    view: View
    wingspan_share: tuple[float, float]
    """Least and largest share of the frame width that a wingspan square to the
    view at the look-at point spans (less only where every butterfly must fit)."""
    whole_track: bool
    """Hold every track in one fixed view when that fits at the least share;
    otherwise (and always if False) look at the butterflies' centre."""


CAMERAS = {
    # behind the start heading (-x), to its right (-y) and above, so that both
    # wings' planforms show through most of the stroke; close
    "follow": Camera(View(azimuth_deg=50.0, elevation_deg=-35.0), (0.40, 0.40), False),
    # from the right side, across the x-z plane that symmetric flapping keeps
    # a flight in, a little from above; far enough for the whole track
    "wide": Camera(View(azimuth_deg=90.0, elevation_deg=-20.0), (0.05, 0.12), True),
}

SMOOTHING_S = 0.1
"""Window of the look-at point's centred running mean, s of flight: one wingbeat
at 10 Hz, so that the beat's bobbing cancels, and centred, so that it does not lag."""
LAG_LIMIT = 0.25
"""The most the look-at point strays from the butterflies' centre, wingspans."""
EDGE_MARGIN = 0.05
"""Share of the frame's width and height kept free of butterflies at each edge."""
REACH = 0.55
"""Radius of a sphere about the body's centre of mass that holds the whole
butterfly in any pose, in wingspans (0.52 for ooe2009: a wing tip)."""


def wingspan_m(butterfly: morphology.ButterflyParams) -> float:
    """Tip-to-tip span with the wings level, m: twice the hinge's y plus the
    outline's largest span."""
    span = float(morphology.wing_outline(butterfly)[:, 1].max())
    return 2.0 * (butterfly.hinge_pos_m[1] + span)


def distance_for_wingspan(wingspan: float, share: float, fovy_deg: float,
                          aspect: float) -> float:
    """Distance, m, at which a wingspan (m) square to the view at the look-at
    point spans `share` of the frame width; aspect is width / height."""
    return wingspan / (2.0 * share * math.tan(math.radians(fovy_deg) / 2.0) * aspect)


def distance_to_fit(offsets: np.ndarray, radius_m: float, view: View, fovy_deg: float,
                    aspect: float) -> float:
    """The least distance, m, at which spheres of radius_m at `offsets` (..., 3)
    from the look-at point (world frame, m), seen along `view`, lie inside the
    frame less EDGE_MARGIN at each edge; aspect is width / height."""
    forward, right, up = view.axes()
    offsets = np.asarray(offsets, dtype=float).reshape(-1, 3)
    depth = offsets @ forward
    need = 0.0
    for axis, half_angle in ((right, _half_angle(fovy_deg, aspect)),
                             (up, _half_angle(fovy_deg, 1.0))):
        # a sphere at c + d f is inside the side plane of the half-angle h when
        # |c.axis| + r / cos h <= (d + c.f) tan h
        side = np.abs(offsets @ axis) + radius_m / math.cos(half_angle)
        need = max(need, float(np.max(side / math.tan(half_angle) - depth)))
    return need


def _half_angle(fovy_deg: float, aspect: float) -> float:
    """Half the field of view across a frame of width aspect (its height 1),
    shrunk by EDGE_MARGIN at both edges, rad."""
    return math.atan((1.0 - 2.0 * EDGE_MARGIN) * aspect * math.tan(math.radians(fovy_deg) / 2.0))


def nearest(flight: replay.Flight, times_s: np.ndarray) -> np.ndarray:
    """Indices of the flight's samples nearest to times_s (clamped), as Flight.sample."""
    dt = flight.time_s[1] - flight.time_s[0]
    return np.clip(np.rint(times_s / dt), 0, len(flight.time_s) - 1).astype(int)


def follow_path(flights: list[replay.Flight], tracks: list[np.ndarray],
                times_s: np.ndarray, wingspan: float) -> np.ndarray:
    """Where a following camera looks at times_s (T,), (T, 3) m: the butterflies'
    mean centre of mass averaged over SMOOTHING_S, at most LAG_LIMIT wingspans
    from their mean centre at that time.

    tracks: each flight's centre-of-mass track at its samples, (S_i, 3) m.
    """
    indices = [nearest(flight, times_s) for flight in flights]
    centre = np.mean([track[index] for track, index in zip(tracks, indices)], axis=0)
    smooth = np.mean([_running_mean(flight, track, index)
                      for flight, track, index in zip(flights, tracks, indices)], axis=0)
    offset = smooth - centre
    norm = np.linalg.norm(offset, axis=1, keepdims=True)
    return centre + offset * np.minimum(1.0, LAG_LIMIT * wingspan / np.maximum(norm, 1e-12))


def _running_mean(flight: replay.Flight, track: np.ndarray, index: np.ndarray) -> np.ndarray:
    """The track (S, 3) averaged over SMOOTHING_S centred on the samples `index`,
    the window shrinking near the ends so that it stays centred, (T, 3)."""
    window = int(round(SMOOTHING_S / 2 / (flight.time_s[1] - flight.time_s[0])))
    half = np.minimum(np.minimum(index, len(track) - 1 - index), window)
    total = np.concatenate([np.zeros((1, 3)), np.cumsum(track, axis=0)])
    return (total[index + half + 1] - total[index - half]) / (2 * half + 1)[:, None]
