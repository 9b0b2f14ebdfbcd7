"""The frame conventions every process shares, as two functions the simulator, the strategy and
the analysis all use (one definition, so that they cannot drift apart):

* angles are wrapped to [-π, π), counter-clockwise from +x, so they stay bounded however many
  turns a robot makes;
* a box's *depth* lies along its heading θ and its *width* across it (BoxSpec, WorldDescription).
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_angle(angle_rad: float) -> float:
    """The same direction, in [-π, π)."""
    return (angle_rad + math.pi) % TWO_PI - math.pi


def box_offsets(width_m: float, depth_m: float) -> tuple[tuple[float, float], ...]:
    """A box's corners in its own frame (x along the heading), counter-clockwise from the
    rear right one. The analysis applies these to many poses at once with numpy."""
    hd, hw = depth_m / 2.0, width_m / 2.0
    return ((-hd, -hw), (hd, -hw), (hd, hw), (-hd, hw))


def box_corners(
    x_m: float, y_m: float, theta_rad: float, width_m: float, depth_m: float
) -> list[tuple[float, float]]:
    """World corners (counter-clockwise) of a box whose depth lies along its heading θ."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return [(x_m + c * u - s * v, y_m + s * u + c * v) for u, v in box_offsets(width_m, depth_m)]
