"""Points near a place, and what the formation derives from one perception's points.

The watcher's map changes on a fraction of ticks, yet every tick the formation clusters the
points and asks which of them are near the formation. :class:`PointIndex` holds the sorted
points, the unhandled ones, and (computed on first use) their clusters; the formation keeps it
in its state and reuses it while the perception's points and the handled set are the same.
Everything in it is a function of those inputs, so reusing it changes no result.

"The same points" is a value, not an object: over the bus every perception is decoded into a
new tuple (the one-process harness hands over the watcher's own, and the test is then one
``is``). Equal points are reused only when that is exact: equal floats are the same bits except
0.0 and -0.0, which can give different results (atan2), so points with a zero coordinate are
reused only as the very same tuple. NaN never equals itself, so it is never reused by value
(nor can it pass the decoder's validation). The handled set is the formation state's own,
carried from step to step: it is compared by identity.

:func:`near` (used by the watcher too, on its x-sorted map) returns a *superset* of the points
within a distance: it lets a caller skip points that cannot pass its own (exact) test, without
ever skipping one that could.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from dataclasses import dataclass, field
from operator import attrgetter

from agents.strategy.clusters import Cluster, cluster_points
from agents.strategy.geometry import Point, Pose

# A pre-filter's distance bound is widened by this (relative and in metres): rounding in the
# exact tests it stands in front of is ~1e-16 relative, so no point that passes them is lost.
BOUND_MARGIN = 1e-9

_x_of = attrgetter("x_m")


def near(
    points_by_x: tuple[Point, ...], centre: Point | Pose, radius_m: float, inner_m: float = 0.0
) -> list[Point]:
    """The points of an x-sorted tuple that may be within ``radius_m`` of ``centre`` and not
    nearer than ``inner_m``, in order: a superset of those truly in that annulus."""
    bound = radius_m * (1.0 + BOUND_MARGIN) + BOUND_MARGIN
    inner = inner_m * (1.0 - BOUND_MARGIN) - BOUND_MARGIN
    cx, cy = centre.x_m, centre.y_m
    first = bisect_left(points_by_x, cx - bound, key=_x_of)
    end = bisect_right(points_by_x, cx + bound, key=_x_of)
    bound_sq = bound * bound
    inner_sq = inner * inner if inner > 0.0 else -1.0
    found = []
    for p in points_by_x[first:end]:
        dy = p.y_m - cy
        if abs(dy) <= bound:
            dx = p.x_m - cx
            if inner_sq <= dx * dx + dy * dy <= bound_sq:
                found.append(p)
    return found


@dataclass(frozen=True, slots=True)
class PointIndex:
    """One perception's points, prepared for the formation (see the module docstring)."""

    points: tuple[Point, ...]  # the perception's points as given: the key, by value
    handled: frozenset[Point]  # the key's other half, by identity
    link_m: float  # the clustering link distance
    by_x: tuple[Point, ...]  # every point, sorted (by x, then y); duplicates kept
    unhandled: tuple[Point, ...]  # the points not handled, sorted, without duplicates
    equal_is_same: bool  # no coordinate of ``points`` is zero: an equal tuple has the same bits
    _clusters: tuple[Cluster, ...] | None = field(default=None, repr=False, compare=False)

    def serves(self, points: tuple[Point, ...], handled: frozenset[Point], link_m: float) -> bool:
        """Whether this index was made from these inputs (see the module docstring)."""
        if handled is not self.handled or link_m != self.link_m:
            return False
        # Tuples compare element by element in C, and so do Structs: about 0.1 µs a point.
        return points is self.points or (self.equal_is_same and points == self.points)

    def clusters(self) -> tuple[Cluster, ...]:
        """cluster_points of the unhandled points, computed on first use (most ticks need none:
        nothing is in the way)."""
        if self._clusters is None:
            object.__setattr__(self, "_clusters", cluster_points(self.unhandled, self.link_m))
        assert self._clusters is not None
        return self._clusters


def index_points(points: tuple[Point, ...], handled: frozenset[Point], link_m: float) -> PointIndex:
    unhandled = (p for p in points if p not in handled) if handled else points
    return PointIndex(
        points=points,
        handled=handled,
        link_m=link_m,
        by_x=tuple(sorted(points)),
        unhandled=tuple(sorted(set(unhandled))),
        equal_is_same=all(p.x_m != 0.0 and p.y_m != 0.0 for p in points),
    )
