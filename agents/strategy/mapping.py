"""The watcher's perception: an obstacle map from lidar, and the destination from vision.

The map is an immutable value (a frozenset of grid cells) updated by a pure function, so the
watcher's memory can be compared, replayed and tested like any other value. What it shares with
the pushers is :class:`PerceptionView`: the destination estimate and the map's cell centres in a
deterministic (sorted) order, so that both pushers, given the same message, compute the same.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import InitVar, dataclass, field

from agents.strategy.coverage import CoverageView
from agents.strategy.geometry import Point, Pose
from bus_schemas.messages import LidarScan, TargetSighting
from bus_schemas.scenario import NoiseSpec, SensorSpec

# Alpha-beta tracker gains for the destination (position α, velocity β). With α = 0.25 a white
# position noise is reduced to √(α/(2−α)) ≈ 0.38 of its σ. β sets how quiet the velocity is: a
# 15 m sighting with 0.5° bearing noise is ±13 cm per tick, and the formation aims up to 30 s
# ahead on the velocity, so its noise is multiplied by 30. Measured in closed loop (noisy
# static truck): β = 0.02 gave ±0.04 m/s and 168 mode switches, β = 0.002 gives ±0.004 m/s and
# 25, and still converges to the moving truck's 0.1 m/s within ~20 s. An α-β tracker has no
# steady-state error for a constant velocity, which is the paper's moving truck.
DEST_ALPHA = 0.25
DEST_BETA = 0.002


@dataclass(frozen=True, slots=True)
class ObstacleMap:
    """Occupied cells of a square grid; cell (i, j) covers [i·res, (i+1)·res) × [j·res, ...).

    ``sorted_cells`` and ``points`` (their centres, in that order, hence sorted by x then y:
    what :func:`map_points` returns) are derived from ``cells`` once, when the value is made.
    The map changes on a fraction of ticks but is read several times per tick, and sorting and
    converting a few hundred cells at every read was most of the watcher's work.
    ``grown_from``, when given, is a map whose cells are a subset of these: only the cells it
    lacks are then sorted in.
    """

    resolution_m: float
    cells: frozenset[tuple[int, int]] = frozenset()
    grown_from: InitVar[ObstacleMap | None] = None
    sorted_cells: tuple[tuple[int, int], ...] = field(init=False, repr=False, compare=False)
    points: tuple[Point, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self, grown_from: ObstacleMap | None) -> None:
        res = self.resolution_m
        if grown_from is None or grown_from.resolution_m != res:
            cells = sorted(self.cells)
            points = [cell_centre(c, res) for c in cells]
        else:
            cells, points = _insert_sorted(grown_from, self.cells - grown_from.cells)
            if len(cells) != len(self.cells):  # grown_from was not a subset: derive afresh
                cells = sorted(self.cells)
                points = [cell_centre(c, res) for c in cells]
        object.__setattr__(self, "sorted_cells", tuple(cells))
        object.__setattr__(self, "points", tuple(points))


def _insert_sorted(
    base: ObstacleMap, fresh: frozenset[tuple[int, int]]
) -> tuple[list[tuple[int, int]], list[Point]]:
    """``base``'s sorted cells and points with ``fresh`` (cells it lacks) inserted in order."""
    cells, points = list(base.sorted_cells), list(base.points)
    res = base.resolution_m
    for cell in sorted(fresh):
        k = bisect_left(cells, cell)
        cells.insert(k, cell)
        points.insert(k, cell_centre(cell, res))
    return cells, points


def empty_map(resolution_m: float) -> ObstacleMap:
    return ObstacleMap(resolution_m, frozenset())


def cell_of(p: Point, resolution_m: float) -> tuple[int, int]:
    return (math.floor(p.x_m / resolution_m), math.floor(p.y_m / resolution_m))


def cell_centre(cell: tuple[int, int], resolution_m: float) -> Point:
    return Point(x_m=(cell[0] + 0.5) * resolution_m, y_m=(cell[1] + 0.5) * resolution_m)


def scan_hits(pose: Pose, scan: LidarScan) -> tuple[Point, ...]:
    """World-frame points where the rays that hit something ended."""
    hits: list[Point] = []
    for k, range_m in enumerate(scan.ranges_m):
        if not (0.0 <= range_m < scan.range_max_m):  # no return (or NaN): nothing there
            continue
        angle = pose.theta_rad + scan.angle_min_rad + k * scan.angle_increment_rad
        hits.append(
            Point(
                x_m=pose.x_m + range_m * math.cos(angle), y_m=pose.y_m + range_m * math.sin(angle)
            )
        )
    return tuple(hits)


def update_map(obstacle_map: ObstacleMap, pose: Pose, scan: LidarScan) -> ObstacleMap:
    """The map with this scan's hits added. Cells are never removed: obstacles are static
    (the paper's constraint 4 has a static environment apart from the truck, which the lidar
    does not see), and a cell seen once stays an obstacle."""
    res = obstacle_map.resolution_m
    new = {cell_of(p, res) for p in scan_hits(pose, scan)}
    if new <= obstacle_map.cells:
        return obstacle_map
    return ObstacleMap(res, obstacle_map.cells | new, obstacle_map)


# How many standard deviations of one lidar hit the map's edges may still move: the planner's
# allowance (map_allowance_m). Cells are never removed, so every noisy hit that lands in free
# space stays there: an edge's mapped position is the *outermost* of all its hits so far, and
# creeps into free space as hits accumulate (measured, gap_2.2 with noisy_static's noise: the
# gap's mapped edges 2-8 cm inside the true ones when first in view, 14-18 cm when the
# formation is at them). The map's edges are therefore conservative for clearance; what they
# are not is stable: a corridor decided clear by less than this allowance closes later.
MAP_ALLOWANCE_SIGMAS = 1.0


def hit_sigma_m(noise: NoiseSpec, range_m: float) -> float:
    """The standard deviation of one lidar hit's position in the world frame at ``range_m``:
    range noise along the ray, bearing noise and the watcher's heading noise across it (both
    × range), and the watcher's position noise, independent."""
    across = range_m * math.hypot(noise.bearing_sigma_rad, noise.pose_sigma_rad)
    return math.sqrt(noise.range_sigma_m**2 + across**2 + noise.pose_sigma_m**2)


def map_allowance_m(noise: NoiseSpec, sensors: SensorSpec, resolution_m: float) -> float:
    """How much nearer the map's obstacle edges may still come than they are now: the
    planner's allowance. MAP_ALLOWANCE_SIGMAS × a hit's σ at the lidar's full range (where an
    edge is first mapped), plus half a cell: a cell's centre stands for hits up to half a cell
    from it, and which cell an edge's hits fall into may change as more of it is seen (without
    noise: 2.5 cm at the default 5 cm cells; with noisy_static's noise 13.6 cm)."""
    sigma = hit_sigma_m(noise, sensors.lidar_range_m)
    return MAP_ALLOWANCE_SIGMAS * sigma + resolution_m / 2.0


def map_points(obstacle_map: ObstacleMap) -> tuple[Point, ...]:
    """Cell centres sorted by cell index: the same map always gives the same sequence (the
    very same tuple, computed when the map was made)."""
    return obstacle_map.points


# ---------------------------------------------------------------------- destination


def sighting_to_world(pose: Pose, sighting: TargetSighting) -> Point:
    """Where a (visible) sighting puts the destination in the world frame."""
    angle = pose.theta_rad + sighting.bearing_rad
    return Point(
        x_m=pose.x_m + sighting.range_m * math.cos(angle),
        y_m=pose.y_m + sighting.range_m * math.sin(angle),
    )


@dataclass(frozen=True, slots=True)
class DestinationEstimate:
    """Filtered destination position and velocity, as of ``tick``."""

    position: Point
    vx_mps: float
    vy_mps: float
    tick: int


def update_destination(
    previous: DestinationEstimate | None,
    measured: Point,
    tick: int,
    dt_s: float,
    alpha: float = DEST_ALPHA,
    beta: float = DEST_BETA,
) -> DestinationEstimate:
    """One α-β tracker step from the previous estimate and a new sighting at ``tick``.

    The first sighting starts at rest. A repeated tick (dt = 0) only corrects the position.
    """
    if previous is None:
        return DestinationEstimate(measured, 0.0, 0.0, tick)
    elapsed_s = max(tick - previous.tick, 0) * dt_s
    px = previous.position.x_m + previous.vx_mps * elapsed_s
    py = previous.position.y_m + previous.vy_mps * elapsed_s
    rx, ry = measured.x_m - px, measured.y_m - py
    vx, vy = previous.vx_mps, previous.vy_mps
    if elapsed_s > 0.0:
        vx += beta * rx / elapsed_s
        vy += beta * ry / elapsed_s
    return DestinationEstimate(Point(x_m=px + alpha * rx, y_m=py + alpha * ry), vx, vy, tick)


def predict_destination(estimate: DestinationEstimate, tick: int, dt_s: float) -> Point:
    """The estimate carried forward at its velocity to ``tick`` (while the truck is unseen)."""
    elapsed_s = max(tick - estimate.tick, 0) * dt_s
    return Point(
        x_m=estimate.position.x_m + estimate.vx_mps * elapsed_s,
        y_m=estimate.position.y_m + estimate.vy_mps * elapsed_s,
    )


@dataclass(frozen=True, slots=True)
class PerceptionView:
    """What the watcher shares (DESIGN: destination and obstacle points, world frame).

    ``destination`` is None until the watcher has seen the destination once.
    ``obstacle_points`` is sorted (by x, then y); the formation relies on that order only for
    reproducibility, never for correctness.
    """

    destination: Point | None
    destination_vx_mps: float
    destination_vy_mps: float
    obstacle_points: tuple[Point, ...]
    # The ground the watcher's lidar covered (coverage.py); None: not said (an older watcher
    # or recording), and the map is taken as the whole truth, as before issue 12.
    coverage: CoverageView | None = None
