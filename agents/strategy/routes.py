"""Driving a lone robot somewhere: a shortest route round convex obstacles, and wheels to follow it.

What a robot taking a role over needs (takeover.py, watcher_takeover.py): to get from wherever it
is to a point near the box without touching the box, the pushers or a mapped obstacle.

* **Obstacles** are convex polygons, counter-clockwise, already *grown* by the robot's radius and
  a margin (``grown``), so the robot is a point among them: the box's footprint, a disc round
  each pusher (an octagon that contains it, ``disc_polygon``), the bounding box of each cluster
  of mapped points (``cluster_polygons``: the shipped obstacles are convex, and a box round
  their points contains them).
* **The route** is the shortest path in the visibility graph of the start, the goal and the
  obstacles' corners (pushed out by ``NODE_CLEARANCE_M``, so a leg along an edge stays outside):
  exact for polygonal obstacles and a few dozen corners, computed afresh each tick (pure, no
  memory to go stale). A start inside a grown obstacle (the robot is closer than the margin) may
  leave it on its first leg; a goal inside one has no route (None).
* **The wheels** (``drive_wheels``) steer at the route's next point within Eq. (5) — every wheel
  in [0, φ̇_MAX], so the robot never reverses: far off its heading it turns about its inner
  wheel (which stands), else it drives with a turn rate proportional to the heading error.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

from agents.strategy.clusters import cluster_points
from agents.strategy.geometry import Point, Pose
from agents.strategy.wheels import WheelSpeeds, clamp_eq5
from bus_schemas.geometry import wrap_angle
from bus_schemas.scenario import RobotParams

Polygon = tuple[Point, ...]  # convex, counter-clockwise

NODE_CLEARANCE_M = 0.01  # route corners this far outside their obstacle
CLUSTER_LINK_M = 0.3  # mapped points this close belong to one obstacle (the map is 5 cm cells)
PIVOT_ABOVE_RAD = 0.8  # heading error beyond which the robot turns about its inner wheel
PIVOT_FRACTION = 0.5  # the outer wheel's share of φ̇_MAX in such a turn
HEADING_GAIN_PER_S = 2.0  # turn rate per radian of heading error while driving
_EPS = 1e-9


# ---------------------------------------------------------------------- obstacles


def rectangle(centre: Pose, half_depth_m: float, half_width_m: float) -> Polygon:
    """A rectangle (depth along the pose's heading), counter-clockwise."""
    c, s = math.cos(centre.theta_rad), math.sin(centre.theta_rad)
    corners = ((1, 1), (-1, 1), (-1, -1), (1, -1))
    return tuple(
        Point(
            x_m=centre.x_m + c * a * half_depth_m - s * b * half_width_m,
            y_m=centre.y_m + s * a * half_depth_m + c * b * half_width_m,
        )
        for a, b in corners
    )


def disc_polygon(centre: Point, radius_m: float, sides: int = 8) -> Polygon:
    """A regular polygon that contains the disc (its edges touch the circle)."""
    r = radius_m / math.cos(math.pi / sides)
    return tuple(
        Point(
            x_m=centre.x_m + r * math.cos((k + 0.5) * 2.0 * math.pi / sides),
            y_m=centre.y_m + r * math.sin((k + 0.5) * 2.0 * math.pi / sides),
        )
        for k in range(sides)
    )


def grown(polygon: Polygon, margin_m: float) -> Polygon:
    """The polygon with every edge moved out by ``margin_m`` (its corners mitred): contains the
    Minkowski sum with a disc of that radius."""
    n = len(polygon)
    out: list[Point] = []
    for k in range(n):
        prev, here, nxt = polygon[k - 1], polygon[k], polygon[(k + 1) % n]
        n1 = _outward_normal(prev, here)
        n2 = _outward_normal(here, nxt)
        scale = margin_m / max(1.0 + n1[0] * n2[0] + n1[1] * n2[1], _EPS)
        out.append(
            Point(x_m=here.x_m + (n1[0] + n2[0]) * scale, y_m=here.y_m + (n1[1] + n2[1]) * scale)
        )
    return tuple(out)


def _outward_normal(a: Point, b: Point) -> tuple[float, float]:
    dx, dy = b.x_m - a.x_m, b.y_m - a.y_m
    length = math.hypot(dx, dy) or 1.0
    return dy / length, -dx / length  # right of a→b: outward for a counter-clockwise polygon


def cluster_polygons(points: tuple[Point, ...], margin_m: float) -> tuple[Polygon, ...]:
    """Each cluster of mapped points as its bounding box, grown by ``margin_m``."""
    polygons: list[Polygon] = []
    for cluster in cluster_points(points, CLUSTER_LINK_M):
        xs = [p.x_m for p in cluster]
        ys = [p.y_m for p in cluster]
        box = (
            Point(x_m=max(xs), y_m=max(ys)),
            Point(x_m=min(xs), y_m=max(ys)),
            Point(x_m=min(xs), y_m=min(ys)),
            Point(x_m=max(xs), y_m=min(ys)),
        )
        polygons.append(grown(box, margin_m))
    return tuple(polygons)


def inside(p: Point, polygon: Polygon) -> bool:
    """Strictly inside the convex polygon."""
    n = len(polygon)
    return all(_cross(polygon[k], polygon[(k + 1) % n], p) > _EPS for k in range(n))


def _cross(a: Point, b: Point, p: Point) -> float:
    return (b.x_m - a.x_m) * (p.y_m - a.y_m) - (b.y_m - a.y_m) * (p.x_m - a.x_m)


def crosses(a: Point, b: Point, polygon: Polygon) -> bool:
    """Whether the segment a→b passes through the polygon's interior (Cyrus–Beck clipping:
    the part of the segment on the inner side of every edge is longer than nothing)."""
    t0, t1 = 0.0, 1.0
    dx, dy = b.x_m - a.x_m, b.y_m - a.y_m
    n = len(polygon)
    for k in range(n):
        p, q = polygon[k], polygon[(k + 1) % n]
        ex, ey = q.x_m - p.x_m, q.y_m - p.y_m
        # inner side: cross(e, x - p) > 0, with x = a + t·d
        start = ex * (a.y_m - p.y_m) - ey * (a.x_m - p.x_m)
        rate = ex * dy - ey * dx
        if abs(rate) < _EPS:
            if start <= _EPS:
                return False
            continue
        t = -start / rate
        if rate > 0.0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t1 - t0 <= _EPS:
            return False
    return t1 - t0 > _EPS


# ---------------------------------------------------------------------- the route


def plan_route(start: Point, goal: Point, obstacles: Sequence[Polygon]) -> tuple[Point, ...] | None:
    """The shortest route from ``start`` to ``goal`` round ``obstacles``: its points after the
    start, the goal last; None if the goal is inside an obstacle or cannot be reached."""
    if any(inside(goal, polygon) for polygon in obstacles):
        return None
    nodes = [start, goal]
    for polygon in obstacles:
        for corner in grown(polygon, NODE_CLEARANCE_M):
            if not any(inside(corner, other) for other in obstacles):
                nodes.append(corner)
    around_start = [polygon for polygon in obstacles if inside(start, polygon)]
    blocking = [polygon for polygon in obstacles if not inside(start, polygon)]

    def visible(i: int, j: int) -> bool:
        walls = blocking if i == 0 else [*blocking, *around_start]
        return not any(crosses(nodes[i], nodes[j], polygon) for polygon in walls)

    best = [math.inf] * len(nodes)
    came_from = [-1] * len(nodes)
    best[0] = 0.0
    queue = [(0.0, 0)]
    while queue:
        cost, i = heapq.heappop(queue)
        if cost > best[i]:
            continue
        if i == 1:
            break
        for j in range(1, len(nodes)):
            if j == i:
                continue
            step = math.hypot(nodes[j].x_m - nodes[i].x_m, nodes[j].y_m - nodes[i].y_m)
            if cost + step < best[j] and visible(i, j):
                best[j] = cost + step
                came_from[j] = i
                heapq.heappush(queue, (best[j], j))
    if math.isinf(best[1]):
        return None
    route: list[Point] = []
    at = 1
    while at != 0:
        route.append(nodes[at])
        at = came_from[at]
    return tuple(reversed(route))


def route_length_m(start: Point, route: Sequence[Point]) -> float:
    length, at = 0.0, start
    for p in route:
        length += math.hypot(p.x_m - at.x_m, p.y_m - at.y_m)
        at = p
    return length


# ---------------------------------------------------------------------- the wheels


def drive_wheels(
    pose: Pose, target: Point, robot: RobotParams, speed_fraction: float = 1.0
) -> WheelSpeeds:
    """Wheels that steer the robot at ``target``, at ``speed_fraction`` of its top speed at most,
    every wheel in [0, φ̇_MAX] (Eq. (5)): see the module docstring."""
    phi_max = robot.phi_max_radps
    error = wrap_angle(math.atan2(target.y_m - pose.y_m, target.x_m - pose.x_m) - pose.theta_rad)
    if abs(error) > PIVOT_ABOVE_RAD:
        outer = PIVOT_FRACTION * phi_max
        return WheelSpeeds(0.0, outer) if error > 0.0 else WheelSpeeds(outer, 0.0)
    fraction = min(max(speed_fraction, 0.0), 1.0)
    v = fraction * phi_max * robot.wheel_radius_m * math.cos(error)
    omega = HEADING_GAIN_PER_S * error
    half_axle = robot.axle_m / 2.0
    phi_l = (v - omega * half_axle) / robot.wheel_radius_m
    phi_r = (v + omega * half_axle) / robot.wheel_radius_m
    top = max(phi_l, phi_r)
    if top > phi_max:
        phi_l, phi_r = phi_l * phi_max / top, phi_r * phi_max / top
    return clamp_eq5(WheelSpeeds(phi_l, phi_r), phi_max)
