"""The watcher: Eqs. (6)–(9) destination tracking and Eq. (12) in its own frame.

The watcher at the origin heading +x unless said otherwise. Its pivot turns at
ω = r·φ̇_MAX/d = 1.333 rad/s, so at 20 Hz the tracking band at distance D is
max(δ_P, 0.6·1.333·0.05·D) = max(0.15, 0.04·D).
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.strategy.geometry import Point, Pose
from agents.strategy.mapping import (
    DestinationEstimate,
    ObstacleMap,
    cell_of,
    empty_map,
)
from agents.strategy.modes import WatcherMode
from agents.strategy.watcher import (
    WatcherMemory,
    eq06_adjust_heading,
    eq08_forward,
    eq09_arrived,
    eq12_watcher,
    initial_watcher_memory,
    watcher_perceive,
    watcher_perception,
    watcher_step,
)
from agents.strategy.wheels import Turn, WheelSpeeds, satisfies_eq5
from tests.strategy.conftest import AXLE, PARAMS, PHI_MAX, ROBOT, SENSORS
from tests.strategy.readings import mk_pose, mk_scan, mk_sighting

ORIGIN = mk_pose(0.0, 0.0, 0.0)


def memory(
    dest: Point | None, *obstacles: Point, mode: WatcherMode = WatcherMode.FORWARD
) -> WatcherMemory:
    cells = frozenset(cell_of(p, 0.05) for p in obstacles)
    estimate = None if dest is None else DestinationEstimate(dest, 0.0, 0.0, 0)
    return WatcherMemory(ObstacleMap(0.05, cells), mode, estimate, 0, 0.05)


def act(m: WatcherMemory, pose: Pose = ORIGIN) -> tuple[WheelSpeeds, WatcherMode]:
    wheels, after = watcher_step(m, pose, PARAMS, ROBOT, SENSORS)
    return wheels, after.mode


def test_eq06_heading_adjustment_condition() -> None:
    assert eq06_adjust_heading(5.0, 0.15, 0.15)  # |y| ≥ δ_P
    assert eq06_adjust_heading(-0.2, 0.0, 0.15)  # x < −δ_P
    assert not eq06_adjust_heading(5.0, 0.1, 0.15)


def test_eq07_heading_adjustment_converges_then_eq09_arrives() -> None:
    """Drive the watcher kinematically (Eq. (1), 20 Hz) towards (10, 5) from heading +x: it turns
    until |y_1,D| is inside the band with x_1,D ≥ δ_P (Eq. (7)), then goes Forward, and ends
    within the standoff (Eq. (9) with the standoff radius)."""
    dest = Point(x_m=10.0, y_m=5.0)
    m = memory(dest)
    x = y = th = 0.0
    modes = []
    for _ in range(1200):
        w, m = watcher_step(m, mk_pose(x, y, th), PARAMS, ROBOT, SENSORS)
        modes.append(m.mode)
        v = ROBOT.wheel_radius_m * (w.phi_l_radps + w.phi_r_radps) / 2
        om = ROBOT.wheel_radius_m * (w.phi_r_radps - w.phi_l_radps) / AXLE
        x, y, th = x + v * math.cos(th) * 0.05, y + v * math.sin(th) * 0.05, th + om * 0.05
    assert modes[0] is WatcherMode.TURN_L
    first_forward = modes.index(WatcherMode.FORWARD)
    assert all(mm is WatcherMode.TURN_L for mm in modes[:first_forward])
    assert modes[-1] is WatcherMode.ARRIVED
    assert math.hypot(dest.x_m - x, dest.y_m - y) <= PARAMS.watcher_standoff_m


def test_eq08_forward_condition() -> None:
    assert eq08_forward(5.0, 0.1, 0.15)
    assert eq08_forward(0.15, -0.14, 0.15)
    assert not eq08_forward(0.1, 0.0, 0.15)  # x < δ_P
    assert not eq08_forward(5.0, 0.15, 0.15)


def test_eq09_arrival_condition() -> None:
    assert eq09_arrived(0.1, 0.05, 0.15)
    assert not eq09_arrived(0.12, 0.1, 0.15)  # √(0.0244) = 0.156 ≥ δ_P


@pytest.mark.parametrize(
    ("dest", "mode_before", "wheels", "mode_after"),
    [
        ((10.0, 0.0), WatcherMode.FORWARD, (8.0, 8.0), WatcherMode.FORWARD),
        # Heading adjustment: the wheel on the turning side at 0 (the paper).
        ((10.0, 1.0), WatcherMode.FORWARD, (0.0, 8.0), WatcherMode.TURN_L),
        ((10.0, -1.0), WatcherMode.FORWARD, (8.0, 0.0), WatcherMode.TURN_R),
        # Band widened at 10 m to 0.04·10.0 = 0.40: y = 0.3 is Forward (δ_P alone would turn).
        ((10.0, 0.3), WatcherMode.TURN_L, (8.0, 8.0), WatcherMode.FORWARD),
        # At 2 m the band is δ_P = 0.15: y = 0.3 turns.
        ((2.0, 0.3), WatcherMode.FORWARD, (0.0, 8.0), WatcherMode.TURN_L),
        # Destination behind: turn to the side of y, keep the side once turning.
        ((-5.0, 0.05), WatcherMode.FORWARD, (0.0, 8.0), WatcherMode.TURN_L),
        ((-5.0, 0.05), WatcherMode.TURN_R, (8.0, 0.0), WatcherMode.TURN_R),
        # Standoff 0.5 m, left only beyond 0.7 m.
        ((0.4, 0.0), WatcherMode.FORWARD, (0.0, 0.0), WatcherMode.ARRIVED),
        ((0.65, 0.0), WatcherMode.ARRIVED, (0.0, 0.0), WatcherMode.ARRIVED),
        ((0.75, 0.0), WatcherMode.ARRIVED, (8.0, 8.0), WatcherMode.FORWARD),
    ],
)
def test_watcher_tracking(
    dest: tuple[float, float],
    mode_before: WatcherMode,
    wheels: tuple[float, float],
    mode_after: WatcherMode,
) -> None:
    w, mode = act(memory(Point(x_m=dest[0], y_m=dest[1]), mode=mode_before))
    assert tuple(w) == wheels and mode is mode_after


def test_no_destination_searches_forward_avoiding_obstacles() -> None:
    """Ambiguity: the truck can be hidden at the start (paper_dynamic): go and look."""
    w, mode = act(memory(None))
    assert w == WheelSpeeds(8.0, 8.0) and mode is WatcherMode.SEARCH
    w, mode = act(memory(None, Point(x_m=0.6, y_m=-0.05)))
    assert w == WheelSpeeds(0.0, 8.0) and mode is WatcherMode.AVOID_TURN_L


def test_eq12_in_the_watchers_own_frame() -> None:
    assert eq12_watcher((Point(x_m=0.5, y_m=0.1),), 0.35, 1.0, AXLE) is Turn.RIGHT
    assert eq12_watcher((Point(x_m=0.5, y_m=-0.1),), 0.35, 1.0, AXLE) is Turn.LEFT
    assert eq12_watcher((Point(x_m=0.5, y_m=0.5),), 0.35, 1.0, AXLE) is None  # |y| > clearance
    assert (
        eq12_watcher((Point(x_m=1.5, y_m=0.0),), 0.35, 1.0, AXLE) is None
    )  # beyond the look-ahead
    assert eq12_watcher((Point(x_m=-0.5, y_m=0.0),), 0.35, 1.0, AXLE) is None  # behind
    # The nearest blocking point decides.
    assert (
        eq12_watcher((Point(x_m=0.8, y_m=0.2), Point(x_m=0.4, y_m=-0.2)), 0.35, 1.0, AXLE)
        is Turn.LEFT
    )


def test_watcher_turns_away_from_an_obstacle_in_its_path_and_keeps_the_side() -> None:
    w, mode = act(memory(Point(x_m=10.0, y_m=0.0), Point(x_m=0.6, y_m=0.05)))
    assert tuple(w) == (8.0, 0.0) and mode is WatcherMode.AVOID_TURN_R
    w, mode = act(
        memory(Point(x_m=10.0, y_m=0.0), Point(x_m=0.6, y_m=0.05), mode=WatcherMode.AVOID_TURN_L)
    )
    assert tuple(w) == (0.0, 8.0) and mode is WatcherMode.AVOID_TURN_L


def test_watcher_follows_the_obstacle_while_the_way_to_the_destination_is_blocked() -> None:
    # Destination 45° left; an obstacle point on that line 0.7 m away, not in the way ahead.
    w, mode = act(memory(Point(x_m=3.0, y_m=3.0), Point(x_m=0.5, y_m=0.5)))
    assert tuple(w) == (8.0, 8.0) and mode is WatcherMode.AVOID_FORWARD
    # Without it the watcher turns left.
    w, mode = act(memory(Point(x_m=3.0, y_m=3.0)))
    assert mode is WatcherMode.TURN_L


def test_watcher_does_not_pivot_into_a_point_beside_it() -> None:
    # A point 0.32 m from the left wheel (pivot disc radius d/2 + r + 0.05 = 0.35), behind the
    # destination's corridor: turning left would sweep it; go straight instead.
    _w, mode = act(memory(Point(x_m=3.0, y_m=3.0), Point(x_m=-0.3, y_m=0.25)))
    assert mode is WatcherMode.AVOID_FORWARD


def test_perceive_maps_and_tracks_the_destination() -> None:
    m0 = initial_watcher_memory(PARAMS)
    assert watcher_perception(m0).destination is None
    scan = mk_scan(-math.pi, math.pi / 2, 5.0, (5.0, 5.0, 2.0, 5.0))  # one hit 2 m ahead
    m1 = watcher_perceive(m0, ORIGIN, scan, mk_sighting(True, 10.0, 0.0), 0, 0.05, PARAMS)
    view1 = watcher_perception(m1)
    assert view1.destination == Point(x_m=10.0, y_m=0.0)
    (hit,) = view1.obstacle_points
    assert hit == pytest.approx(Point(x_m=2.025, y_m=0.025))
    # Not visible: the estimate is kept (carried forward at its velocity, here 0).
    m2 = watcher_perceive(m1, ORIGIN, scan, mk_sighting(False, 0.0, 0.0), 1, 0.05, PARAMS)
    assert watcher_perception(m2).destination == Point(x_m=10.0, y_m=0.0)
    assert m0.obstacle_map == empty_map(PARAMS.map_resolution_m)  # values are never mutated


@settings(max_examples=100, deadline=None)
@given(
    st.floats(-20, 20),
    st.floats(-20, 20),
    st.floats(-7, 7),
    st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2)), max_size=10),
    st.sampled_from(list(WatcherMode)),
)
def test_eq05_watcher_wheels_in_bounds_and_deterministic(
    dx: float, dy: float, th: float, pts: list[tuple[float, float]], mode: WatcherMode
) -> None:
    m = memory(Point(x_m=dx, y_m=dy), *(Point(x_m=x, y_m=y) for x, y in pts), mode=mode)
    pose = mk_pose(0.0, 0.0, th)
    a, b = (
        watcher_step(m, pose, PARAMS, ROBOT, SENSORS),
        watcher_step(m, pose, PARAMS, ROBOT, SENSORS),
    )
    assert a == b
    assert satisfies_eq5(a[0], PHI_MAX)
