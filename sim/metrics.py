"""Run metrics computed from ground truth. Pure Python (no pymunk), so analysis can use it too.

* :class:`DeviationTracker`: the paper's figure of merit (Figs. 5 and 7). The virtual robot is the
  midpoint of the two pushers (k pushers: their centroid, :func:`virtual_robot_xy`); d(t) is its
  distance from the box centre; the deviation is |d(t) − d(0)|. The paper reports its mean over
  the run: 0.0316 m (static), 0.0211 m (moving).
* :class:`FormationMembers`: which robots the formation's figures are taken from: the start's
  pushers, and a pusher role's new holder in its predecessor's place from the tick it touches
  the box (the simulator and ``pushwatch analyze`` follow the same rule).
* :class:`ClearanceTracker`: the smallest gap seen between the box / each robot and any obstacle,
  0 when touching or overlapping.
* :class:`DriveWithoutBoxTracker`: the longest distance a pusher drove while away from the box
  (a pusher that lost the box must stop, not go on to the truck alone).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

from bus_schemas.geometry import box_corners

Point = tuple[float, float]
Polygon = Sequence[Point]


def virtual_robot_xy(pusher_a_xy: Point, pusher_b_xy: Point, *more_xy: Point) -> Point:
    """The virtual robot: the pushers' centroid (two: their midpoint, as the paper). The one
    arithmetic the simulator and ``pushwatch analyze`` share, so their figures agree to the
    last bit: summed in the order given (the simulator's: pusher_1, pusher_k, those between)."""
    if more_xy:
        xy = (pusher_a_xy, pusher_b_xy, *more_xy)
        return sum(p[0] for p in xy) / len(xy), sum(p[1] for p in xy) / len(xy)
    return (pusher_a_xy[0] + pusher_b_xy[0]) / 2.0, (pusher_a_xy[1] + pusher_b_xy[1]) / 2.0


class DeviationTracker:
    """Fed once per control tick; keeps d(0), the current, mean and max |d − d0|.

    The mean is over every sample fed, the first one (deviation 0 by definition) included.
    """

    def __init__(self) -> None:
        self._initial_distance_m: float | None = None
        self._current_m = 0.0
        self._sum_m = 0.0
        self._max_m = 0.0
        self._samples = 0

    def update(
        self, box_xy: Point, pusher_a_xy: Point, pusher_b_xy: Point, *more_xy: Point
    ) -> float:
        """Adds one tick's sample and returns its deviation |d − d0| in metres; d is the
        distance from the box to the virtual robot, the pushers' centroid (k ≥ 2 pushers:
        ``more_xy`` are the others; two: their midpoint, as the paper)."""
        mid_x, mid_y = virtual_robot_xy(pusher_a_xy, pusher_b_xy, *more_xy)
        distance = math.hypot(box_xy[0] - mid_x, box_xy[1] - mid_y)
        if self._initial_distance_m is None:
            self._initial_distance_m = distance
        deviation = abs(distance - self._initial_distance_m)
        self._current_m = deviation
        self._sum_m += deviation
        self._max_m = max(self._max_m, deviation)
        self._samples += 1
        return deviation

    @property
    def initial_distance_m(self) -> float | None:
        """d(0), or None before the first sample."""
        return self._initial_distance_m

    @property
    def current_m(self) -> float:
        return self._current_m

    @property
    def mean_m(self) -> float:
        return self._sum_m / self._samples if self._samples else 0.0

    @property
    def max_m(self) -> float:
        return self._max_m

    @property
    def samples(self) -> int:
        return self._samples


class FormationMembers:
    """The robots the formation's figures (deviation, drive without the box) are taken from:
    pusher_1 … pusher_k's holders, in that order. A robot that took a pusher role over stands
    in its predecessor's place once told (:meth:`replaced`); until it first touches the box
    there is no formation to measure, so no tick is sampled (:meth:`sampled`)."""

    def __init__(self, members: Sequence[str]) -> None:
        self.members: tuple[str, ...] = tuple(members)
        self.joining: str | None = None  # a pusher role's new holder not at the box yet

    def replaced(self, gone: str, robot: str) -> None:
        """``gone``'s pusher role went to ``robot`` (nothing to do if it held no pusher role)."""
        if gone in self.members:
            self.members = tuple(robot if r == gone else r for r in self.members)
            self.joining = robot

    def sampled(self, contact: Mapping[str, bool]) -> bool:
        """Whether this tick is measured, given every robot's box contact at it."""
        if self.joining is not None and contact[self.joining]:
            self.joining = None
        return self.joining is None


# ---------------------------------------------------------------------- planar geometry


def point_segment_distance(p: Point, a: Point, b: Point) -> float:
    abx, aby = b[0] - a[0], b[1] - a[1]
    apx, apy = p[0] - a[0], p[1] - a[1]
    length_sq = abx * abx + aby * aby
    t = 0.0 if length_sq == 0.0 else min(max((apx * abx + apy * aby) / length_sq, 0.0), 1.0)
    return math.hypot(apx - t * abx, apy - t * aby)


def _edges(polygon: Polygon) -> Iterable[tuple[Point, Point]]:
    return zip(polygon, [*polygon[1:], polygon[0]], strict=True)


def point_in_convex_polygon(p: Point, polygon: Polygon) -> bool:
    """Inside or on the boundary; either vertex order."""
    sign = 0.0
    for a, b in _edges(polygon):
        cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        if cross != 0.0:
            if sign != 0.0 and (cross > 0.0) != (sign > 0.0):
                return False
            sign = cross
    return True


def point_polygon_distance(p: Point, polygon: Polygon) -> float:
    """Distance from a point to a convex polygon, 0 inside it."""
    if point_in_convex_polygon(p, polygon):
        return 0.0
    return min(point_segment_distance(p, a, b) for a, b in _edges(polygon))


def _separated_along_an_edge_normal(a: Polygon, b: Polygon) -> bool:
    for p, q in _edges(a):
        nx, ny = q[1] - p[1], p[0] - q[0]
        a_proj = [nx * x + ny * y for x, y in a]
        b_proj = [nx * x + ny * y for x, y in b]
        if max(a_proj) < min(b_proj) or max(b_proj) < min(a_proj):
            return True
    return False


def convex_polygons_overlap(a: Polygon, b: Polygon) -> bool:
    """Separating-axis test: convex polygons are disjoint iff some edge normal separates them."""
    return not (_separated_along_an_edge_normal(a, b) or _separated_along_an_edge_normal(b, a))


def polygon_distance(a: Polygon, b: Polygon) -> float:
    """Gap between two convex polygons, 0 if they touch or overlap.

    For disjoint convex polygons the closest pair always involves a vertex of one of them.
    """
    if convex_polygons_overlap(a, b):
        return 0.0
    one_way = min(point_segment_distance(p, s, e) for p in a for s, e in _edges(b))
    other_way = min(point_segment_distance(p, s, e) for p in b for s, e in _edges(a))
    return min(one_way, other_way)


class ClearanceTracker:
    """The smallest gap to any obstacle, over the run, of the box and of each (circular) robot."""

    def __init__(
        self,
        obstacles: Sequence[Polygon],
        box_width_m: float,
        box_depth_m: float,
        robot_radius_m: float,
    ) -> None:
        self._obstacles = [list(polygon) for polygon in obstacles]
        self._box_width_m = box_width_m
        self._box_depth_m = box_depth_m
        self._robot_radius_m = robot_radius_m
        self.min_box_m = math.inf
        self.min_robot_m: dict[str, float] = {}

    def update(
        self, box_x_m: float, box_y_m: float, box_theta_rad: float, robots: Mapping[str, Point]
    ) -> None:
        if not self._obstacles:
            return
        corners = box_corners(box_x_m, box_y_m, box_theta_rad, self._box_width_m, self._box_depth_m)
        box_gap = min(polygon_distance(corners, obstacle) for obstacle in self._obstacles)
        self.min_box_m = min(self.min_box_m, box_gap)
        for name, centre in robots.items():
            gap = min(point_polygon_distance(centre, obstacle) for obstacle in self._obstacles)
            clearance = max(gap - self._robot_radius_m, 0.0)
            self.min_robot_m[name] = min(self.min_robot_m.get(name, math.inf), clearance)

    @property
    def min_any_robot_m(self) -> float:
        return min(self.min_robot_m.values(), default=math.inf)


# A pusher this far (gap between its circle and the box's outline) from the box is not pushing
# it: the box-sensing fan reaches 1 m, a pusher in contact has a gap of 0.
AWAY_FROM_BOX_M = 0.3


class DriveWithoutBoxTracker:
    """How far a robot drove while it was away from the box: per robot, the longest stretch
    (metres travelled while its gap to the box stays above ``away_m``), and the longest of all.

    A pusher that loses the box should stop (the box-lost fail safe: at most ``box_lost_ticks``
    of driving on); one that goes on to the truck without it drives metres. Fed once per
    control tick with ground truth.
    """

    def __init__(
        self,
        box_width_m: float,
        box_depth_m: float,
        robot_radius_m: float,
        away_m: float = AWAY_FROM_BOX_M,
    ) -> None:
        self._box_width_m = box_width_m
        self._box_depth_m = box_depth_m
        self._robot_radius_m = robot_radius_m
        self._away_m = away_m
        self._last: dict[str, Point] = {}
        self._stretch_m: dict[str, float] = {}
        self.max_by_robot_m: dict[str, float] = {}

    def update(
        self, box_x_m: float, box_y_m: float, box_theta_rad: float, robots: Mapping[str, Point]
    ) -> None:
        corners = box_corners(box_x_m, box_y_m, box_theta_rad, self._box_width_m, self._box_depth_m)
        for name, centre in robots.items():
            gap = point_polygon_distance(centre, corners) - self._robot_radius_m
            last = self._last.get(name, centre)
            self._last[name] = centre
            if gap <= self._away_m:
                self._stretch_m[name] = 0.0
                self.max_by_robot_m.setdefault(name, 0.0)
                continue
            step = math.hypot(centre[0] - last[0], centre[1] - last[1])
            stretch = self._stretch_m.get(name, 0.0) + step
            self._stretch_m[name] = stretch
            self.max_by_robot_m[name] = max(self.max_by_robot_m.get(name, 0.0), stretch)

    @property
    def max_m(self) -> float:
        return max(self.max_by_robot_m.values(), default=0.0)
