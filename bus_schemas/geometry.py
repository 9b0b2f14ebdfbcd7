"""The frame conventions every process shares, as functions the simulator, the strategy, the
analysis and the scenario checks all use (one definition, so that they cannot drift apart):

* angles are wrapped to [-π, π), counter-clockwise from +x, so they stay bounded however many
  turns a robot makes;
* a rectangle is given by its centre, its angle θ and its two sides: ``size_x_m`` along its
  own x (the direction θ), ``size_y_m`` across it. Its corners run counter-clockwise from the
  rear right one (−x, −y in its own frame);
* a box's (and the truck's) *depth* lies along its heading θ and its *width* across it
  (BoxSpec, TruckSpec, WorldDescription); an obstacle rectangle's ``width_m`` lies along its
  own x and its ``height_m`` along its own y (ObstacleSpec).
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_angle(angle_rad: float) -> float:
    """The same direction, in [-π, π)."""
    return (angle_rad + math.pi) % TWO_PI - math.pi


def rectangle_offsets(size_x_m: float, size_y_m: float) -> tuple[tuple[float, float], ...]:
    """A rectangle's corners in its own frame, counter-clockwise from the rear right one."""
    hx, hy = size_x_m / 2.0, size_y_m / 2.0
    return ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))


def rectangle_corners(
    x_m: float, y_m: float, theta_rad: float, size_x_m: float, size_y_m: float
) -> list[tuple[float, float]]:
    """World corners (counter-clockwise) of a rectangle whose side ``size_x_m`` lies along θ."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    offsets = rectangle_offsets(size_x_m, size_y_m)
    return [(x_m + c * u - s * v, y_m + s * u + c * v) for u, v in offsets]


def box_offsets(width_m: float, depth_m: float) -> tuple[tuple[float, float], ...]:
    """A box's corners in its own frame (x along the heading), counter-clockwise from the
    rear right one. The analysis applies these to many poses at once with numpy."""
    return rectangle_offsets(depth_m, width_m)


def box_corners(
    x_m: float, y_m: float, theta_rad: float, width_m: float, depth_m: float
) -> list[tuple[float, float]]:
    """World corners (counter-clockwise) of a box whose depth lies along its heading θ."""
    return rectangle_corners(x_m, y_m, theta_rad, depth_m, width_m)
