"""Issue 12: where the map is known — the watcher's coverage, its wire form, the formation's
hold for ground nobody scanned, and the watcher's scouting. Pure: no world, no bus."""

from __future__ import annotations

import math

import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.strategy.coverage import (
    Corridor,
    CoverageView,
    coverage_message,
    coverage_view,
    empty_area,
    first_unscanned,
    scanned_cells,
    update_area,
)
from agents.strategy.formation import formation_step, initial_formation_state
from agents.strategy.geometry import Point
from agents.strategy.mapping import PerceptionView
from agents.strategy.modes import Mode
from agents.strategy.scouting import FormationSeen, scout_target
from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.scenario import BoxSpec, RobotParams, StrategyParams
from tests.strategy.readings import mk_pose, mk_scan

C = 0.25
RAYS = 72
FULL = 2.0 * math.pi / RAYS
PARAMS, ROBOT, BOX = StrategyParams(), RobotParams(), BoxSpec()
LEFT, RIGHT = mk_pose(-0.55, 0.6, 0.0), mk_pose(-0.55, -0.6, 0.0)


def open_scan(range_m: float = 5.0) -> m.LidarScan:
    return mk_scan(-math.pi, FULL, 5.0, (range_m,) * RAYS)


def test_an_open_scan_covers_its_disc_and_nothing_beyond() -> None:
    area = update_area(empty_area(C), mk_pose(0.0, 0.0, 0.0), open_scan())
    view = area.view
    assert view.scanned(0.0, 0.0) and view.scanned(4.8, 0.1) and view.scanned(-3.0, 3.0)
    assert not view.scanned(5.3, 0.0) and not view.scanned(4.0, 4.0)


def test_the_ground_behind_a_hit_is_not_scanned_but_the_hit_cell_is() -> None:
    ranges = [5.0] * RAYS
    ranges[RAYS // 2] = 2.0  # the ray straight ahead (angle 0) hits at 2 m
    area = update_area(empty_area(C), mk_pose(0.0, 0.0, 0.0), mk_scan(-math.pi, FULL, 5.0, ranges))
    assert area.view.scanned(1.0, 0.01) and area.view.scanned(2.01, 0.01)  # free, hit cell
    assert not area.view.scanned(3.5, 0.01)  # in the shadow
    assert area.view.scanned(3.5, 1.5)  # beside it, other rays went on


def test_coverage_only_grows_and_an_old_scan_changes_nothing() -> None:
    first = update_area(empty_area(C), mk_pose(0.0, 0.0, 0.0), open_scan())
    again = update_area(first, mk_pose(0.0, 0.0, 0.0), open_scan())
    assert again is first
    moved = update_area(first, mk_pose(3.0, 0.0, 0.0), open_scan())
    assert moved.view.scanned(7.5, 0.0) and moved.view.scanned(-4.5, 0.0)


@given(st.lists(st.tuples(st.integers(-40, 40), st.integers(-40, 40)), min_size=0, max_size=200))
def test_runs_round_trip_through_the_wire(cells: list[tuple[int, int]]) -> None:
    view = CoverageView.of_cells(C, cells)
    payload = codec.encode(coverage_message(view, 0.0))
    back = coverage_view(codec.decode(m.Coverage, payload))
    assert back.runs == view.runs
    for i, j in cells:
        assert back.scanned((i + 0.5) * C, (j + 0.5) * C)
    assert len(view.runs) <= len(set(cells))  # merged into runs along rows


def test_the_wire_form_is_bounded_keeping_the_rows_nearest_the_watcher() -> None:
    cells = [(2 * i, j) for j in range(-100, 101) for i in range(100)]  # 20100 single-cell runs
    message = coverage_message(CoverageView.of_cells(C, cells), near_y_m=0.0)
    assert len(message.runs) == m.MAX_COVERAGE_RUNS
    rows = {r.row for r in message.runs}
    assert 0 in rows and -100 not in rows and 100 not in rows
    codec.encode(message)  # within the contract's bounds


def test_a_perception_without_coverage_still_decodes_and_one_with_it_round_trips() -> None:
    old = (
        b'{"header":{"sender":"watcher","seq":0,"tick":0,"stamp_ns":0},'
        b'"destination_valid":true,"destination":{"x_m":5.0,"y_m":15.0},'
        b'"destination_vx_mps":0.0,"destination_vy_mps":0.0,"obstacle_points":[],'
        b'"map_resolution_m":0.05}'
    )
    assert codec.decode(m.Perception, old).coverage is None
    cov = m.Coverage(cell_m=C, runs=(m.CoverageRun(row=0, first_column=-2, cells=5),))
    new = msgspec.structs.replace(codec.decode(m.Perception, old), coverage=cov)
    payload = codec.encode(new)
    assert b'"runs":[[0,-2,5]]' in payload  # compact on the wire
    assert codec.decode(m.Perception, payload) == new


def test_a_nan_or_out_of_range_coverage_is_refused_at_encode() -> None:
    bad = m.Coverage(cell_m=float("nan"), runs=())
    with pytest.raises(codec.EncodeError, match="cell_m"):
        codec.encode(bad)
    with pytest.raises(codec.EncodeError, match=r"runs\[0\]\[2\]"):
        codec.encode(m.Coverage(cell_m=C, runs=(m.CoverageRun(row=0, first_column=0, cells=0),)))


def test_first_unscanned_is_the_nearest_along_the_corridor_and_stops_at_a_mapped_point() -> None:
    view = CoverageView.of_cells(C, [(i, j) for i in range(-4, 16) for j in range(-8, 8)])
    corridor = Corridor(0.0, 6.0, 1.0)  # ends beyond the scanned 4 m
    found = first_unscanned(view, mk_pose(0.0, 0.0, 0.0), corridor, ())
    assert found is not None and found.x_m == pytest.approx(4.0, abs=0.13)
    wall = (Point(x_m=3.0, y_m=0.0),)  # a mapped point in the way: behind it does not count
    assert first_unscanned(view, mk_pose(0.0, 0.0, 0.0), corridor, wall) is None


def _perception(view: CoverageView | None) -> PerceptionView:
    return PerceptionView(Point(x_m=20.0, y_m=0.0), 0.0, 0.0, (), view)


def _steps(view: CoverageView | None, n: int) -> list[Mode]:
    state = initial_formation_state(LEFT, RIGHT)
    modes = []
    for _ in range(n):
        state = formation_step(state, LEFT, RIGHT, _perception(view), PARAMS, ROBOT, BOX)
        modes.append(state.mode)
    return modes


def test_the_formation_holds_for_ground_nobody_scanned_and_goes_on_once_it_is() -> None:
    near = CoverageView.of_cells(C, [(i, j) for i in range(-8, 12) for j in range(-12, 12)])
    everything = CoverageView.of_cells(C, [(i, j) for i in range(-8, 90) for j in range(-12, 12)])
    assert _steps(everything, 3)[-1] is Mode.TRACK_FORWARD
    held = _steps(near, 3)
    assert held[-1] is Mode.WAIT_SCAN
    state = initial_formation_state(LEFT, RIGHT)
    for view in (near, near, near, everything, everything):
        state = formation_step(state, LEFT, RIGHT, _perception(view), PARAMS, ROBOT, BOX)
    assert state.mode is Mode.TRACK_FORWARD and state.unscanned is None


def test_a_hold_says_where_and_is_bounded() -> None:
    near = CoverageView.of_cells(C, [(i, j) for i in range(-8, 12) for j in range(-12, 12)])
    state = initial_formation_state(LEFT, RIGHT)
    state = formation_step(state, LEFT, RIGHT, _perception(near), PARAMS, ROBOT, BOX)
    state = formation_step(state, LEFT, RIGHT, _perception(near), PARAMS, ROBOT, BOX)
    assert state.mode is Mode.WAIT_SCAN
    assert state.unscanned is not None and state.unscanned.x_m == pytest.approx(3.0, abs=0.2)
    for _ in range(int(90.0 / 0.1) + 2):
        state = formation_step(state, LEFT, RIGHT, _perception(near), PARAMS, ROBOT, BOX)
    assert state.mode is Mode.STALLED
    assert "unscanned for 90 s" in state.stall_reason


def test_a_perception_that_says_nothing_of_its_coverage_is_the_whole_truth() -> None:
    assert _steps(None, 3)[-1] is Mode.TRACK_FORWARD


def test_the_watcher_scouts_the_formations_request_then_its_corridor_then_the_truck() -> None:
    config = (PARAMS, ROBOT, BOX)
    truck = Point(x_m=20.0, y_m=0.0)
    near = CoverageView.of_cells(C, [(i, j) for i in range(-8, 12) for j in range(-12, 12)])
    ask = Point(x_m=9.0, y_m=9.0)  # unscanned: asked for, it goes first
    seen = FormationSeen(LEFT, RIGHT, "wait_scan", ask)
    assert scout_target(seen, truck, near, (), config) == ask
    seen = FormationSeen(LEFT, RIGHT, "track_forward")
    target = scout_target(seen, truck, near, (), config)
    assert target is not None and target.y_m == pytest.approx(0.0)  # on the centreline
    assert target.x_m == pytest.approx(3.0, abs=0.2)  # where the known ground ends
    everything = CoverageView.of_cells(C, [(i, j) for i in range(-8, 90) for j in range(-12, 12)])
    assert scout_target(seen, truck, everything, (), config) is None  # the truck it is
    assert scout_target(None, truck, near, (), config) is None  # no formation heard
    assert scout_target(seen, None, near, (), config) is None  # no destination yet


def test_on_a_detour_the_watcher_escorts_the_formation() -> None:
    everything = CoverageView.of_cells(C, [(i, j) for i in range(-8, 90) for j in range(-12, 12)])
    seen = FormationSeen(LEFT, RIGHT, "avoid_pass")
    target = scout_target(seen, Point(x_m=20.0, y_m=0.0), everything, (), (PARAMS, ROBOT, BOX))
    assert target is not None and 0.0 < target.x_m < 8.0 and target.y_m == pytest.approx(0.0)


def test_scanned_cells_of_a_partial_fan_stay_inside_it() -> None:
    # 90° ahead only: nothing behind the robot is covered.
    scan = mk_scan(-math.pi / 4, math.pi / 2 / 17, 5.0, (5.0,) * 18)
    rows = scanned_cells(mk_pose(0.0, 0.0, 0.0), scan, C)
    cells = {(i, j) for j, cols in rows.items() for i in cols}
    assert (8, 0) in cells and (-8, 0) not in cells and (0, 8) not in cells
