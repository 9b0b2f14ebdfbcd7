"""Frames, angle wrapping and the virtual robot."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from agents.strategy.geometry import (
    Point,
    circular_mean,
    to_local,
    to_world,
    virtual_robot,
)
from bus_schemas.geometry import wrap_angle
from tests.strategy.readings import mk_pose

coords = st.floats(-1e3, 1e3, allow_nan=False)
angles = st.floats(-20.0, 20.0, allow_nan=False)


def test_wrap_angle_range_and_identity() -> None:
    assert wrap_angle(0.0) == 0.0
    assert math.isclose(wrap_angle(3 * math.pi / 2), -math.pi / 2)
    assert math.isclose(wrap_angle(-3 * math.pi / 2), math.pi / 2)
    assert wrap_angle(math.pi) == -math.pi  # [-π, π): π maps to -π


def test_to_local_by_hand() -> None:
    # A robot at (1, 2) heading +y: a point 3 m further along +y is 3 m ahead, one at +x is right.
    frame = mk_pose(1.0, 2.0, math.pi / 2)
    ahead = to_local(frame, Point(x_m=1.0, y_m=5.0))
    right = to_local(frame, Point(x_m=2.0, y_m=2.0))
    assert math.isclose(ahead.x_m, 3.0) and abs(ahead.y_m) < 1e-12
    assert abs(right.x_m) < 1e-12 and math.isclose(right.y_m, -1.0)


@given(coords, coords, angles, coords, coords)
def test_local_world_round_trip(x: float, y: float, th: float, px: float, py: float) -> None:
    frame = mk_pose(x, y, th)
    back = to_world(frame, to_local(frame, Point(x_m=px, y_m=py)))
    assert math.isclose(back.x_m, px, abs_tol=1e-8) and math.isclose(back.y_m, py, abs_tol=1e-8)


def test_virtual_robot_is_midpoint_with_circular_mean_heading() -> None:
    # Headings 179° and -179°: the arithmetic mean (0°) points backwards; the circular one is 180°.
    left = mk_pose(0.0, 0.6, math.radians(179.0))
    right = mk_pose(0.0, -0.6, math.radians(-179.0))
    vir = virtual_robot(left, right)
    assert (vir.x_m, vir.y_m) == (0.0, 0.0)
    assert math.isclose(abs(vir.theta_rad), math.pi, abs_tol=1e-12)
    assert math.isclose(circular_mean(0.1, 0.3), 0.2)
