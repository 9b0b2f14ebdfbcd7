"""Where the map is known: the ground the watcher's lidar has covered (issue 12, the long wall).

The obstacle map says where obstacles *are*; it cannot say where they are not. A point missing
from it is free ground only if a ray of the lidar has passed over it. So the watcher also keeps
the cells its rays covered, on a coarse grid (COVERAGE_CELL_M), and shares them in its
perception; the formation treats a cell nobody scanned in its corridor ahead as unknown ground
(formation.py, "Unscanned ground") and the watcher scouts it (scouting.py).

A cell counts as scanned when its centre lies in the lidar's free space — nearer than what the
ray nearest its bearing measured (a ray without a return measured its full range) — or when a
ray's hit falls in it. *Choice:* the nearest ray, not both rays bracketing the bearing: with
both, every cell whose centre lies a few centimetres in front of an obstacle's face stayed
unscanned wherever the next ray hit the face (72 rays, 5° apart), and the formation held for
ground next to obstacles the watcher had plainly seen. Cells are never removed (the world is static
apart from the truck, which the lidar does not see).

Two forms: :class:`ScannedArea` (the watcher's memory: the set of cells, and the runs it shares,
derived once when the value is made) and :class:`CoverageView` (what a receiver queries: per
grid row the sorted run boundaries, bisected). Runs go on the wire as
``bus_schemas.messages.CoverageRun``: [row, first column, cells].
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from agents.strategy.geometry import Frame, Point, Pose
from agents.strategy.point_index import near
from bus_schemas.messages import MAX_COVERAGE_RUNS, Coverage, CoverageRun, LidarScan

if TYPE_CHECKING:  # at run time numpy is imported in the functions that use it
    import numpy as np

# 0.25 m: a twentieth of the lidar's range, under a third of the box's width: a cell nobody
# scanned is never hidden inside the corridor's margin (0.2 m). The map's own 5 cm cells would
# be 25 times the cells and wire size for no decision that needs them.
COVERAGE_CELL_M = 0.25

Run = tuple[int, int, int]  # (row j, first column i, cells): cells (i..i+n-1, j) scanned


@dataclass(frozen=True, slots=True)
class ScannedArea:
    """The cells (i, j) covering [i·c, (i+1)·c) × [j·c, (j+1)·c) that the lidar has covered, as
    the shared :class:`CoverageView` (rows of run boundaries). Grown row by row: a scan adds a
    few dozen rows' worth of columns, merged into those rows only."""

    view: CoverageView

    @property
    def cell_m(self) -> float:
        return self.view.cell_m


def empty_area(cell_m: float = COVERAGE_CELL_M) -> ScannedArea:
    return ScannedArea(CoverageView.of_runs(cell_m, ()))


def update_area(area: ScannedArea, pose: Pose, scan: LidarScan) -> ScannedArea:
    """The area with what this scan covered added (the same value if it added nothing)."""
    rows = dict(area.view.rows)
    changed = False
    for j, columns in scanned_cells(pose, scan, area.cell_m).items():
        old = rows.get(j, ())
        merged = _merge(old, _bounds(columns))
        if merged != old:
            rows[j] = merged
            changed = True
    if not changed:
        return area
    return ScannedArea(CoverageView.of_rows(area.cell_m, rows))


def _bounds(columns: Iterable[int]) -> tuple[int, ...]:
    """Sorted distinct columns as run boundaries (first, end, first, end, …)."""
    out: list[int] = []
    for i in sorted(set(columns)):
        if out and out[-1] == i:
            out[-1] = i + 1
        else:
            out.extend((i, i + 1))
    return tuple(out)


def _merge(a: tuple[int, ...], b: tuple[int, ...]) -> tuple[int, ...]:
    """The union of two rows' runs, as boundaries."""
    return _spans_bounds([*a, *b]) if a else b


def scanned_cells(pose: Pose, scan: LidarScan, cell_m: float) -> dict[int, list[int]]:
    """The cells one scan from ``pose`` covered (see the module docstring): row → columns."""
    import numpy as np  # here: an agent without scan holds never imports numpy

    n = len(scan.ranges_m)
    if n < 2 or scan.angle_increment_rad <= 0.0:
        return {}
    ranges = np.nan_to_num(np.asarray(scan.ranges_m, dtype=float), nan=0.0)
    ranges = np.clip(ranges, 0.0, scan.range_max_m)
    full_circle = n * scan.angle_increment_rad >= 2.0 * math.pi - 1e-9
    reach = float(ranges.max())
    i0, i1 = math.floor((pose.x_m - reach) / cell_m), math.floor((pose.x_m + reach) / cell_m)
    j0, j1 = math.floor((pose.y_m - reach) / cell_m), math.floor((pose.y_m + reach) / cell_m)
    ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
    dx = (ii + 0.5) * cell_m - pose.x_m
    dy = (jj + 0.5) * cell_m - pose.y_m
    dist = np.hypot(dx, dy)
    bearing = np.arctan2(dy, dx) - pose.theta_rad - scan.angle_min_rad
    if full_circle:
        bearing = np.mod(bearing, 2.0 * math.pi)
    else:
        bearing = np.mod(bearing + math.pi, 2.0 * math.pi) - math.pi
    u = bearing / scan.angle_increment_rad
    k = np.rint(u).astype(int)  # the ray nearest the centre's bearing
    if full_circle:
        inside = np.ones(k.shape, dtype=bool)
        k = np.mod(k, n)
    else:
        inside = (k >= 0) & (k < n)
        k = np.clip(k, 0, n - 1)
    free = inside & (dist <= ranges[k])
    hit_i, hit_j = _hit_cells(pose, scan, ranges, cell_m)
    columns = np.concatenate((ii[free], hit_i))
    rows = np.concatenate((jj[free], hit_j))
    out: dict[int, list[int]] = {}
    for j in np.unique(rows):
        out[int(j)] = columns[rows == j].tolist()
    return out


def _hit_cells(
    pose: Pose, scan: LidarScan, ranges: np.ndarray, cell_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """The columns and rows of the cells the scan's hits fall in."""
    import numpy as np  # here: an agent without scan holds never imports numpy

    k = np.nonzero(ranges < scan.range_max_m)[0]
    angle = pose.theta_rad + scan.angle_min_rad + k * scan.angle_increment_rad
    x = pose.x_m + ranges[k] * np.cos(angle)
    y = pose.y_m + ranges[k] * np.sin(angle)
    return np.floor(x / cell_m).astype(int), np.floor(y / cell_m).astype(int)


# ---------------------------------------------------------------------- the receiver's side


@dataclass(frozen=True, slots=True)
class CoverageView:
    """The shared coverage: its ``runs`` (what goes on the wire) and, derived from them, per
    row j the run boundaries (first, end, first, end, …; end exclusive), ascending, which
    :meth:`scanned` bisects."""

    cell_m: float
    rows: Mapping[int, tuple[int, ...]]
    runs: tuple[Run, ...] = field(init=False, compare=False, repr=False)
    # The same cells as a dense boolean grid (first row, first column, grid[row, column]),
    # made on the first query (:func:`_known`): a receiver queries one perception's coverage
    # a few thousand cells a tick, and a look-up per row with searchsorted was most of a
    # pusher's tick (cProfile, harness paper_static: 0.35 s of 2.7 s).
    _grid: tuple[int, int, np.ndarray] | None = field(
        default=None, init=False, compare=False, repr=False
    )

    def __post_init__(self) -> None:
        runs = [
            (j, b[k], b[k + 1] - b[k])
            for j in sorted(self.rows)
            for b in (self.rows[j],)
            for k in range(0, len(b), 2)
        ]
        object.__setattr__(self, "runs", tuple(runs))

    @staticmethod
    def of_runs(cell_m: float, runs: Iterable[Run]) -> CoverageView:
        rows: dict[int, list[int]] = {}
        for j, first, n in runs:
            rows.setdefault(j, []).extend((first, first + n))
        return CoverageView(cell_m, {j: _spans_bounds(b) for j, b in rows.items()})

    @staticmethod
    def of_cells(cell_m: float, cells: Iterable[tuple[int, int]]) -> CoverageView:
        """From cells (i, j): what tests and small worlds write."""
        return CoverageView.of_runs(cell_m, ((j, i, 1) for i, j in cells))

    @staticmethod
    def of_rows(cell_m: float, rows: Mapping[int, tuple[int, ...]]) -> CoverageView:
        return CoverageView(cell_m, dict(rows))

    def scanned(self, x_m: float, y_m: float) -> bool:
        """Whether the cell holding this world point was covered."""
        bounds = self.rows.get(math.floor(y_m / self.cell_m))
        if bounds is None:
            return False
        return bisect_right(bounds, math.floor(x_m / self.cell_m)) % 2 == 1


def _spans_bounds(flat: list[int]) -> tuple[int, ...]:
    """Boundaries (first, end, …) of possibly unsorted, overlapping or touching spans."""
    spans = sorted(zip(flat[::2], flat[1::2], strict=True))
    out: list[int] = []
    for first, end in spans:
        if out and first <= out[-1]:
            out[-1] = max(out[-1], end)
        else:
            out.extend((first, end))
    return tuple(out)


def bounded(view: CoverageView, max_runs: int, near_row: int) -> CoverageView:
    """At most ``max_runs`` of the view's runs: those of the rows nearest ``near_row`` (the
    watcher's own). A receiver then finds the far rows unscanned: unknown, never free."""
    if len(view.runs) <= max_runs:
        return view
    kept = sorted(view.runs, key=lambda r: (abs(r[0] - near_row), r[0], r[1]))[:max_runs]
    return CoverageView.of_runs(view.cell_m, sorted(kept))


@dataclass(frozen=True, slots=True)
class Corridor:
    """A rectangle ahead of a pose, in its frame: x_from_m ≤ x ≤ x_to_m, |y| ≤ half_width_m."""

    x_from_m: float
    x_to_m: float
    half_width_m: float


def corridor_end_m(points_by_x: tuple[Point, ...], pose: Pose, corridor: Corridor) -> float:
    """Where the corridor's free part ends: at the nearest mapped point in it (the ground behind
    an obstacle in the way is never driven over: Eq. (10) turns the formation first), else at
    its far end."""
    frame = Frame.of(pose)
    end = corridor.x_to_m
    reach = math.hypot(max(corridor.x_to_m, -corridor.x_from_m), corridor.half_width_m)
    for p in near(points_by_x, pose, reach):
        q = frame.local(p)
        if corridor.x_from_m <= q.x_m < end and abs(q.y_m) <= corridor.half_width_m:
            end = q.x_m
    return end


def _known(coverage: CoverageView, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Per cell (i[k], j[k]): whether it was scanned."""
    import numpy as np  # here: an agent without scan holds never imports numpy

    j0, i0, grid = _grid_of(coverage)
    rows, columns = j - j0, i - i0
    inside = (rows >= 0) & (rows < grid.shape[0]) & (columns >= 0) & (columns < grid.shape[1])
    known = np.zeros(i.shape, dtype=bool)
    known[inside] = grid[rows[inside], columns[inside]]
    return known


def _grid_of(coverage: CoverageView) -> tuple[int, int, np.ndarray]:
    """The view's cells as a dense grid (made once per view: CoverageView._grid)."""
    import numpy as np  # here: an agent without scan holds never imports numpy

    if coverage._grid is None:
        runs = coverage.runs
        if not runs:
            made: tuple[int, int, np.ndarray] = (0, 0, np.zeros((0, 0), dtype=bool))
        else:
            j0, j1 = min(r[0] for r in runs), max(r[0] for r in runs)
            i0, i1 = min(r[1] for r in runs), max(r[1] + r[2] for r in runs)
            grid = np.zeros((j1 - j0 + 1, i1 - i0), dtype=bool)
            for j, first, n in runs:
                grid[j - j0, first - i0 : first - i0 + n] = True
            made = (j0, i0, grid)
        object.__setattr__(coverage, "_grid", made)
    assert coverage._grid is not None
    return coverage._grid


def unscanned_near(
    coverage: CoverageView, centre: Point, outer_m: float, inner_m: float = 0.0
) -> tuple[Point, ...]:
    """The centres (world frame) of the unscanned cells whose centre is within the annulus
    inner_m ≤ ρ ≤ outer_m about ``centre``, by cell index: what a turn about that centre may
    sweep (formation.py takes each as a point standing for its cell)."""
    import numpy as np  # here: an agent without scan holds never imports numpy

    c = coverage.cell_m
    i0, i1 = math.floor((centre.x_m - outer_m) / c), math.floor((centre.x_m + outer_m) / c)
    j0, j1 = math.floor((centre.y_m - outer_m) / c), math.floor((centre.y_m + outer_m) / c)
    ii, jj = (a.ravel() for a in np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1)))
    x, y = (ii + 0.5) * c, (jj + 0.5) * c
    rho = np.hypot(x - centre.x_m, y - centre.y_m)
    inside = (rho <= outer_m) & (rho >= inner_m)
    unknown = inside & ~_known(coverage, ii, jj)
    return tuple(
        Point(x_m=float(a), y_m=float(b)) for a, b in zip(x[unknown], y[unknown], strict=True)
    )


def first_unscanned(
    coverage: CoverageView, pose: Pose, corridor: Corridor, points_by_x: tuple[Point, ...]
) -> Point | None:
    """The nearest point (world frame; sampled every half cell, along x first) of the
    corridor's free part whose cell nobody scanned, or None: all of it is known ground."""
    import numpy as np  # here: an agent without scan holds never imports numpy

    x_to = corridor_end_m(points_by_x, pose, corridor)
    if x_to <= corridor.x_from_m:
        return None
    step = coverage.cell_m / 2.0
    nx = max(1, math.ceil((x_to - corridor.x_from_m) / step))
    ny = max(1, math.ceil(2.0 * corridor.half_width_m / step))
    xs = corridor.x_from_m + (x_to - corridor.x_from_m) * np.arange(nx + 1) / nx
    ys = corridor.half_width_m * (2.0 * np.arange(ny + 1) / ny - 1.0)
    x, y = (a.ravel() for a in np.meshgrid(xs, ys, indexing="ij"))  # x-major: nearest first
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    wx, wy = pose.x_m + c * x - s * y, pose.y_m + s * x + c * y
    i = np.floor(wx / coverage.cell_m).astype(int)
    j = np.floor(wy / coverage.cell_m).astype(int)
    known = _known(coverage, i, j)
    if known.all():
        return None
    k = int(np.argmin(known))
    return Point(x_m=float(wx[k]), y_m=float(wy[k]))


# ---------------------------------------------------------------------- the wire


def coverage_message(view: CoverageView, near_y_m: float) -> Coverage:
    """The contract's form of a view, bounded (:func:`bounded`) to MAX_COVERAGE_RUNS runs,
    those of the rows nearest ``near_y_m`` (the watcher's own) kept."""
    kept = bounded(view, MAX_COVERAGE_RUNS, math.floor(near_y_m / view.cell_m))
    return Coverage(
        cell_m=kept.cell_m,
        runs=tuple(CoverageRun(row=j, first_column=i, cells=n) for j, i, n in kept.runs),
    )


def coverage_view(message: Coverage) -> CoverageView:
    """A received coverage as the strategy queries it."""
    return CoverageView.of_runs(
        message.cell_m, ((r.row, r.first_column, r.cells) for r in message.runs)
    )
