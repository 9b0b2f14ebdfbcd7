"""How deep two planar shapes overlap: circles (the robots) and convex polygons (the box, the
truck, obstacles). Pure Python, for the scenario checks.

Each function returns a *depth*: positive when the shapes overlap (by how much one would have
to move to clear the other), zero when they touch, negative when they are apart. For two
circles or a circle and a polygon a negative depth is minus the gap; for two polygons it is
minus the widest gap along any edge normal, which is at most the true gap (enough to say that
they are apart, which is all the checks ask).

Polygons are convex, in either vertex order, with no repeated vertex (the scenario checks
refuse anything else before they measure).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

Point = tuple[float, float]
Polygon = Sequence[Point]


def edges(polygon: Polygon) -> Iterator[tuple[Point, Point]]:
    """Each side of a polygon, as (start, end), the last one closing it."""
    return zip(polygon, [*polygon[1:], polygon[0]], strict=True)


def segment_distance(p: Point, a: Point, b: Point) -> float:
    """Distance from ``p`` to the segment a–b."""
    abx, aby = b[0] - a[0], b[1] - a[1]
    apx, apy = p[0] - a[0], p[1] - a[1]
    length_sq = abx * abx + aby * aby
    t = 0.0 if length_sq == 0.0 else min(max((apx * abx + apy * aby) / length_sq, 0.0), 1.0)
    return math.hypot(apx - t * abx, apy - t * aby)


def contains(polygon: Polygon, p: Point) -> bool:
    """Inside or on the boundary: ``p`` is on the same side of every edge."""
    sign = 0.0
    for a, b in edges(polygon):
        cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        if cross != 0.0:
            if sign != 0.0 and (cross > 0.0) != (sign > 0.0):
                return False
            sign = cross
    return True


def signed_distance(p: Point, polygon: Polygon) -> float:
    """Distance from ``p`` to the polygon's boundary, negative inside."""
    distance = min(segment_distance(p, a, b) for a, b in edges(polygon))
    return -distance if contains(polygon, p) else distance


def circles_depth(a: Point, radius_a_m: float, b: Point, radius_b_m: float) -> float:
    return radius_a_m + radius_b_m - math.hypot(b[0] - a[0], b[1] - a[1])


def circle_polygon_depth(centre: Point, radius_m: float, polygon: Polygon) -> float:
    return radius_m - signed_distance(centre, polygon)


def polygons_depth(a: Polygon, b: Polygon) -> float:
    """Separating axes: over every edge normal of both, the least push that clears the shadows.

    Convex polygons overlap iff their shadows (projections) overlap on every edge normal of
    both; the least push along those normals is then how far one must move to clear the other
    (one inside the other included), and negative when some normal separates them.
    """
    depth = math.inf
    for polygon in (a, b):
        for p, q in edges(polygon):
            length = math.hypot(q[0] - p[0], q[1] - p[1])
            nx, ny = (q[1] - p[1]) / length, (p[0] - q[0]) / length
            shadow_a = [nx * x + ny * y for x, y in a]
            shadow_b = [nx * x + ny * y for x, y in b]
            # How far a must move along the normal, one way or the other, to clear b.
            push = min(max(shadow_a) - min(shadow_b), max(shadow_b) - min(shadow_a))
            depth = min(depth, push)
    return depth
