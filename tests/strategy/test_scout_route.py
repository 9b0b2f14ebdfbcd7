"""Issue 12: a scouting watcher keeps clear of the formation and the box's path (scout_route.py).

The geometry is two_deaths' (paper_static_two_spares): the pair held at the box at (3.1, 4.0),
heading 1.41 rad, and the new watcher 4 m behind it, where it stood when it began to scout.
Pure: the watcher's own tick, its pose carried on by its wheels (dead reckoning), an open
lidar; no world, no bus.
"""

from __future__ import annotations

import math

import pytest

from agents.strategy.dead_reckoning import dead_reckoned
from agents.strategy.geometry import Point, Pose, distance, to_local
from agents.strategy.routes import inside
from agents.strategy.scout_route import (
    clear_of_formation,
    formation_shape,
    in_the_way,
    scout_waypoint,
)
from agents.strategy.scouting import FormationSeen
from agents.strategy.watcher import initial_watcher_memory
from agents.strategy.watcher_tick import WatcherConfig, WatcherReadings, watcher_tick
from agents.strategy.wheels import satisfies_eq5
from bus_schemas.scenario import BoxSpec, RobotParams, SensorSpec, StrategyParams
from tests.strategy.readings import mk_pose, mk_scan, mk_sighting

PARAMS, ROBOT, BOX = StrategyParams(scan_holds=True), RobotParams(), BoxSpec()  # it scouts
CONFIG = WatcherConfig(params=PARAMS, robot=ROBOT, sensors=SensorSpec(), box=BOX)
LEFT, RIGHT = mk_pose(2.42, 3.49, 1.41), mk_pose(3.62, 3.31, 1.41)
TRUCK = Point(x_m=5.0, y_m=15.0)
BEHIND = mk_pose(-0.7, 2.8, 0.5)
DT_S = 0.1
RAYS = 72
OPEN_SCAN = mk_scan(-math.pi, 2.0 * math.pi / RAYS, 5.0, (5.0,) * RAYS)


def _box_centre() -> Point:
    """Where the pair's box is: its centre r + depth/2 ahead of their midpoint."""
    heading = LEFT.theta_rad
    ahead = ROBOT.radius_m + BOX.depth_m / 2.0
    return Point(
        x_m=(LEFT.x_m + RIGHT.x_m) / 2.0 + ahead * math.cos(heading),
        y_m=(LEFT.y_m + RIGHT.y_m) / 2.0 + ahead * math.sin(heading),
    )


def _gap_to_box_m(p: Pose) -> float:
    """The watcher's surface gap to the box (a rectangle), from its centre."""
    centre = _box_centre()
    local = to_local(
        Pose(x_m=centre.x_m, y_m=centre.y_m, theta_rad=1.41), Point(x_m=p.x_m, y_m=p.y_m)
    )
    dx = max(abs(local.x_m) - BOX.depth_m / 2.0, 0.0)
    dy = max(abs(local.y_m) - BOX.width_m / 2.0, 0.0)
    return math.hypot(dx, dy) - ROBOT.radius_m


def _sighting(pose: Pose) -> object:
    bearing = math.atan2(TRUCK.y_m - pose.y_m, TRUCK.x_m - pose.x_m) - pose.theta_rad
    return mk_sighting(
        True, distance(pose, TRUCK), math.atan2(math.sin(bearing), math.cos(bearing))
    )


def test_the_keep_out_holds_box_pushers_and_the_ground_ahead_and_a_point_in_it_moves_out() -> None:
    shape = formation_shape(LEFT, RIGHT, ROBOT, BOX)
    assert inside(_box_centre(), shape.core)
    assert all(inside(Point(x_m=p.x_m, y_m=p.y_m), shape.core) for p in (LEFT, RIGHT))
    heading = (math.cos(1.41), math.sin(1.41))
    just_ahead = Point(x_m=_box_centre().x_m + heading[0], y_m=_box_centre().y_m + heading[1])
    assert inside(just_ahead, shape.keep_out) and not inside(just_ahead, shape.core)
    moved = clear_of_formation(just_ahead, shape)
    assert not inside(moved, shape.keep_out)
    assert to_local(shape.vir, moved).x_m == pytest.approx(shape.keep_out_front_m + 0.05)
    far = Point(x_m=_box_centre().x_m + 4 * heading[0], y_m=_box_centre().y_m + 4 * heading[1])
    assert clear_of_formation(far, shape) == far  # outside: unchanged


def test_from_behind_the_way_ahead_runs_through_the_formation_and_the_route_goes_round() -> None:
    shape = formation_shape(LEFT, RIGHT, ROBOT, BOX)
    start = Point(x_m=BEHIND.x_m, y_m=BEHIND.y_m)
    target = clear_of_formation(Point(x_m=3.6, y_m=6.5), shape)
    assert in_the_way(start, target, shape)
    waypoint = scout_waypoint(BEHIND, target, shape, (), ROBOT)
    assert waypoint is not None and waypoint != target
    assert not in_the_way(start, waypoint, shape)  # its first leg passes the formation's side
    # Ahead of the box, in its path, the way on is forwards: no route.
    ahead = mk_pose(3.2, 5.6, 1.41)
    assert scout_waypoint(ahead, Point(x_m=3.9, y_m=8.5), shape, (), ROBOT) == Point(
        x_m=3.9, y_m=8.5
    )


@pytest.mark.parametrize(
    "start",
    [
        pytest.param(BEHIND, id="behind"),
        pytest.param(mk_pose(1.0, 4.2, 0.0), id="beside-left"),
        pytest.param(mk_pose(4.5, 2.0, 1.9), id="behind-right"),
    ],
)
def test_a_watcher_scouting_from_behind_keeps_clear_of_the_box_and_scans_the_way(
    start: Pose,
) -> None:
    """two_deaths: the formation holds for the unscanned ground ahead of it; the watcher,
    behind it, scouts that ground and escorts the formation from ahead. Before scout_route.py
    it drove straight through the box (a spare that became the watcher collides with it, and
    turned it); now it goes round the formation."""
    ahead = Point(x_m=3.65, y_m=6.6)  # 2.2 m ahead of the box's front: the hold's spot
    seen = FormationSeen(LEFT, RIGHT, "wait_scan", ahead)
    memory = initial_watcher_memory(PARAMS)
    pose = start
    closest = math.inf
    spot_scanned = None
    for tick in range(300):
        readings = WatcherReadings(pose, OPEN_SCAN, _sighting(pose), DT_S)  # type: ignore[arg-type]
        out = watcher_tick(CONFIG, tick, readings, (), memory, seen)
        memory = out.memory
        assert satisfies_eq5(out.wheels, ROBOT.phi_max_radps)
        closest = min(closest, _gap_to_box_m(pose))
        if spot_scanned is None and memory.scanned.view.scanned(ahead.x_m, ahead.y_m):
            spot_scanned = tick
        pose = dead_reckoned(pose, out.wheels, ROBOT, DT_S)
    assert spot_scanned is not None, "the hold's spot was never scanned"
    assert closest > 0.3, f"the watcher came within {closest:.2f} m of the box"
    # It ends ahead of the box (escorting the holding formation), where it scans what the
    # formation needs next.
    shape = formation_shape(LEFT, RIGHT, ROBOT, BOX)
    assert to_local(shape.vir, Point(x_m=pose.x_m, y_m=pose.y_m)).x_m > shape.keep_out_front_m - 0.3
