"""Planar geometry: poses, points, frame transforms, the pushers' virtual robot.

All angles are radians, counter-clockwise from the world +x axis. A robot's *local* frame has +x
along its heading and +y to its left, as in the paper's Fig. 1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from bus_schemas.geometry import wrap_angle
from bus_schemas.messages import Point as Point  # re-exported: the strategy's point
from bus_schemas.messages import Pose2

# A planar pose in the world frame, theta the heading: the contract's own type, so the poses the
# simulator measures reach the strategy as they arrive, with no copy in between. Point (a point in
# some frame: the function using it says which) is the contract's too, for the same reason: the
# watcher's map points go on the bus and reach the pushers' strategy as decoded. A Point's hash
# depends on its type's address, so it differs from process to process: no result may depend on
# the order in which a set of Points iterates (membership, any(), or sort it first).
Pose = Pose2


def distance(a: Point | Pose, b: Point | Pose) -> float:
    return math.hypot(a.x_m - b.x_m, a.y_m - b.y_m)


def to_local(frame: Pose, p: Point) -> Point:
    """World point -> coordinates in ``frame`` (x ahead, y left)."""
    dx, dy = p.x_m - frame.x_m, p.y_m - frame.y_m
    c, s = math.cos(frame.theta_rad), math.sin(frame.theta_rad)
    return Point(x_m=c * dx + s * dy, y_m=-s * dx + c * dy)


class Frame(NamedTuple):
    """A pose with the cosine and sine of its heading computed once, to transform many points:
    ``Frame.of(pose).local(p)`` is exactly ``to_local(pose, p)`` (the same arithmetic)."""

    x_m: float
    y_m: float
    cos: float
    sin: float

    @classmethod
    def of(cls, pose: Pose) -> Frame:
        return cls(pose.x_m, pose.y_m, math.cos(pose.theta_rad), math.sin(pose.theta_rad))

    def local(self, p: Point) -> Point:
        dx, dy = p.x_m - self.x_m, p.y_m - self.y_m
        c, s = self.cos, self.sin
        return Point(x_m=c * dx + s * dy, y_m=-s * dx + c * dy)


def to_world(frame: Pose, p: Point) -> Point:
    """Coordinates in ``frame`` -> world point."""
    c, s = math.cos(frame.theta_rad), math.sin(frame.theta_rad)
    return Point(x_m=frame.x_m + c * p.x_m - s * p.y_m, y_m=frame.y_m + s * p.x_m + c * p.y_m)


def circular_mean(a_rad: float, b_rad: float) -> float:
    """Mean direction of two headings (the bisector), in [-π, π).

    An arithmetic mean is wrong across ±π (mean of 179° and -179° is 180°, not 0°). For two
    exactly opposite headings the mean is undefined; atan2(0, 0) = 0 is returned, which never
    happens in a formation whose pushers face the same box edge.
    """
    return wrap_angle(
        math.atan2(math.sin(a_rad) + math.sin(b_rad), math.cos(a_rad) + math.cos(b_rad))
    )


def virtual_robot(left: Pose, right: Pose) -> Pose:
    """The paper's virtual robot: midpoint of the two pushers, heading the circular mean.

    Symmetric in its arguments up to float rounding of the sum, so both pushers compute the
    same pose as long as they pass (left, right) in the same order, which formation_step does.
    """
    return Pose(
        x_m=(left.x_m + right.x_m) / 2.0,
        y_m=(left.y_m + right.y_m) / 2.0,
        theta_rad=circular_mean(left.theta_rad, right.theta_rad),
    )


def centroid_robot(poses: Sequence[Pose]) -> Pose:
    """The virtual robot of k ≥ 2 pushers: their centroid, heading the circular mean of all
    theirs. The sums run left to right from the first pose, so for two pushers every float is
    :func:`virtual_robot`'s (the paper's midpoint and bisector), bit for bit."""
    if len(poses) < 2:
        raise ValueError("a formation has at least two pushers")
    first, rest = poses[0], poses[1:]
    k = float(len(poses))
    sin_sum = sum((math.sin(p.theta_rad) for p in rest), math.sin(first.theta_rad))
    cos_sum = sum((math.cos(p.theta_rad) for p in rest), math.cos(first.theta_rad))
    return Pose(
        x_m=sum((p.x_m for p in rest), first.x_m) / k,
        y_m=sum((p.y_m for p in rest), first.y_m) / k,
        theta_rad=wrap_angle(math.atan2(sin_sum, cos_sum)),
    )


def left_normal(theta_rad: float) -> Point:
    """Unit vector 90° counter-clockwise of a heading."""
    return Point(x_m=-math.sin(theta_rad), y_m=math.cos(theta_rad))
