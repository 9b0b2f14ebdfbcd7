"""Taking a pusher role over (issue 14): routes, the docking tick, the formation's hold.

The closed-loop cases run the pymunk world with the pure ticks (tests/harness/takeover_loop.py):
the right pusher's body starts as a spare off the box and must dock beside the left pusher, which
holds until the spare's state says it is at the box, then both re-form and deliver.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.strategy.formation import initial_formation_state
from agents.strategy.geometry import Point
from agents.strategy.modes import Mode
from agents.strategy.pusher_tick import (
    PusherConfig,
    PusherInputs,
    TimedPose,
    initial_pusher_memory,
    pusher_tick,
)
from agents.strategy.routes import crosses, drive_wheels, inside, plan_route, rectangle
from agents.strategy.takeover import (
    TakeoverConfig,
    TakeoverEvent,
    TakeoverMode,
    approach_point,
    box_estimate,
    dock_pose,
    next_takeover_mode,
)
from agents.strategy.vacancy import (
    HOLD_EVENT,
    REFORM_EVENT,
    Hold,
    PusherRoleStatus,
    announces_docked,
    formation_hold,
)
from agents.strategy.watcher_takeover import (
    WatcherTakeoverMemory,
    initial_watcher_takeover_memory,
    takeover_station,
    watcher_station,
    watcher_takeover_tick,
)
from agents.strategy.watcher_tick import WatcherConfig, WatcherReadings
from agents.strategy.wheels import STOPPED, satisfies_eq5
from bus_schemas.scenario import InitialPose, SensorSpec
from tests.harness.closed_loop import MODERATE_NOISE
from tests.harness.takeover_loop import run_pusher_takeover, run_watcher_takeover, turned
from tests.strategy.conftest import BOX, PARAMS, PHI_MAX, ROBOT, SPACING, pushers_at
from tests.strategy.readings import mk_box, mk_pose, mk_scan, mk_sighting

# ---------------------------------------------------------------------- routes


def test_a_route_goes_round_the_box_not_through_it() -> None:
    box = rectangle(mk_pose(0.0, 0.0, 0.0), 0.5, 1.0)
    start, goal = Point(x_m=-2.0, y_m=0.0), Point(x_m=2.0, y_m=0.0)
    assert crosses(start, goal, box)
    route = plan_route(start, goal, [box])
    assert route is not None and route[-1] == goal
    legs = list(zip((start, *route[:-1]), route, strict=True))
    assert not any(crosses(a, b, box) for a, b in legs)
    assert len(route) == 3  # two corners of one side, then the goal


def test_no_route_to_a_goal_inside_an_obstacle() -> None:
    box = rectangle(mk_pose(0.0, 0.0, 0.0), 0.5, 1.0)
    assert plan_route(Point(x_m=-3.0, y_m=0.0), Point(x_m=0.0, y_m=0.2), [box]) is None


@given(
    st.floats(-5, 5), st.floats(-5, 5), st.floats(-math.pi, math.pi),
    st.floats(-5, 5), st.floats(-5, 5), st.floats(0, 1),
)  # fmt: skip
def test_driving_wheels_always_satisfy_eq5(
    x: float, y: float, theta: float, tx: float, ty: float, fraction: float
) -> None:
    wheels = drive_wheels(mk_pose(x, y, theta), Point(x_m=tx, y_m=ty), ROBOT, fraction)
    assert satisfies_eq5(wheels, PHI_MAX)


@given(
    st.floats(-4, 4), st.floats(-4, 4), st.floats(-4, 4), st.floats(-4, 4),
    st.floats(-math.pi, math.pi), st.floats(0.1, 1.5), st.floats(0.1, 1.5),
)  # fmt: skip
def test_a_route_never_crosses_an_obstacle(
    sx: float, sy: float, gx: float, gy: float, theta: float, half_d: float, half_w: float
) -> None:
    box = rectangle(mk_pose(0.0, 0.0, theta), half_d, half_w)
    start, goal = Point(x_m=sx, y_m=sy), Point(x_m=gx, y_m=gy)
    route = plan_route(start, goal, [box])
    if route is None:
        return  # the goal inside the box (or the start walled in): nothing to follow
    legs = list(zip((start, *route[:-1]), route, strict=True))
    # only a start inside the (grown) obstacle may leave it on the first leg
    assert inside(start, box) or not crosses(*legs[0], box)
    assert not any(crosses(a, b, box) for a, b in legs[1:])


# ---------------------------------------------------------------------- where it docks


def test_the_dock_pose_is_the_formations_place_beside_the_partner() -> None:
    config = TakeoverConfig.for_pair("right", SPACING, ROBOT, BOX)
    left, right = pushers_at(-0.55, 0.0, 0.3)  # a formation turned by 0.3 rad
    dock = dock_pose(config, mk_pose(9.0, 9.0, 0.0), left)
    assert math.hypot(dock.x_m - right.x_m, dock.y_m - right.y_m) < 1e-9
    assert dock.theta_rad == pytest.approx(0.3)
    box = box_estimate(config, dock)
    # the box centre is depth/2 + r ahead of the pair's midpoint
    mid_x, mid_y = (left.x_m + right.x_m) / 2.0, (left.y_m + right.y_m) / 2.0
    ahead = BOX.depth_m / 2.0 + ROBOT.radius_m
    assert box.x_m == pytest.approx(mid_x + ahead * math.cos(0.3))
    assert box.y_m == pytest.approx(mid_y + ahead * math.sin(0.3))
    back = approach_point(dock)
    assert math.hypot(back.x_m - dock.x_m, back.y_m - dock.y_m) == pytest.approx(0.7)


def test_without_a_partner_the_station_is_the_dock() -> None:
    config = TakeoverConfig.for_pair("left", SPACING, ROBOT, BOX)
    station = mk_pose(1.0, 2.0, 0.5)
    assert dock_pose(config, station, None) == station


def test_docked_is_never_left_and_only_docking_reaches_it() -> None:
    for event in TakeoverEvent:
        assert next_takeover_mode(TakeoverMode.DOCKED, event) is TakeoverMode.DOCKED
        if next_takeover_mode(TakeoverMode.APPROACH, event) is TakeoverMode.DOCKED:
            pytest.fail("docked straight from the approach")


# ---------------------------------------------------------------------- the hold


def test_the_formation_holds_while_a_pusher_role_is_vacant_or_taken_over() -> None:
    vacant = formation_hold(True, (PusherRoleStatus("pusher_2", None),))
    assert vacant.holding and "pusher_2 vacant" in vacant.reason
    coming = formation_hold(True, (PusherRoleStatus("pusher_2", "spare_1", "takeover_dock"),))
    assert coming.holding and "spare_1" in coming.reason
    silent = formation_hold(True, (PusherRoleStatus("pusher_2", "spare_1", None),))
    assert silent.holding
    docked = formation_hold(True, (PusherRoleStatus("pusher_2", "spare_1", "takeover_docked"),))
    assert not docked.holding
    assert not formation_hold(True, (PusherRoleStatus("pusher_2", "r", "track_forward"),)).holding
    assert formation_hold(False, ()).holding
    assert announces_docked("stop") and not announces_docked("takeover_approach")


def _pusher_inputs(tick: int, hold_reason: str | None) -> PusherInputs:
    left, right = pushers_at(-0.55, 0.0)
    ranges = [0.0] * 5
    box = mk_box(-math.radians(24.0), math.radians(12.0), 1.0, ranges, True)
    hold = None if hold_reason is None else Hold(True, hold_reason)
    return PusherInputs(
        tick=tick, own=left, box=box, own_previous=left, partner=TimedPose(tick - 1, right),
        partner_gone=False, joined_tick=0, hold=hold,
    )  # fmt: skip


def test_pusher_tick_stops_while_held_and_re_forms_after() -> None:
    left, right = pushers_at(-0.55, 0.0)
    config = PusherConfig("left", left, right, PARAMS, ROBOT, BOX)
    memory = initial_pusher_memory(config)
    out = pusher_tick(config, _pusher_inputs(1, "pusher_2 vacant"), memory)
    assert out.wheels == STOPPED
    assert [e.kind for e in out.events] == [HOLD_EVENT]
    again = pusher_tick(config, _pusher_inputs(2, "pusher_2 vacant"), out.memory)
    assert again.wheels == STOPPED and again.events == ()  # said once
    assert again.memory.box_seen_tick == 2 and again.memory.contact_tick == 2  # still watching
    free = pusher_tick(config, _pusher_inputs(3, None), again.memory)
    assert REFORM_EVENT in [e.kind for e in free.events]
    assert free.memory.held == ""
    assert free.memory.formation.spacing_m == initial_formation_state(left, right).spacing_m
    assert free.memory.formation.mode is Mode.STOP  # no perception yet: it waits for one


# ---------------------------------------------------------------------- closed loop

SPARE_STARTS = [
    pytest.param(InitialPose(x_m=-3.0, y_m=-2.0, theta_rad=0.0), id="behind-right"),
    pytest.param(InitialPose(x_m=-3.0, y_m=2.0, theta_rad=0.0), id="behind-left-past-partner"),
    pytest.param(InitialPose(x_m=0.0, y_m=-3.0, theta_rad=math.pi / 2), id="right-facing-box"),
    pytest.param(InitialPose(x_m=2.5, y_m=-2.0, theta_rad=math.pi), id="ahead-right-round-box"),
    pytest.param(InitialPose(x_m=-2.0, y_m=0.0, theta_rad=math.pi), id="behind-facing-away"),
]


@pytest.mark.parametrize("start", SPARE_STARTS)
def test_a_spare_docks_at_the_vacant_side_and_the_team_delivers(start: InitialPose) -> None:
    r = run_pusher_takeover(start)
    assert r.docked_tick is not None and r.docked_tick <= 200, r.events  # ≤ 20 s
    assert r.reformed_tick == r.docked_tick + 1  # the partner hears it a tick later
    assert r.min_partner_gap_m > 0.5  # never near the pusher holding the box
    assert not r.touched_box_before_dock
    assert r.box_moved_m < 0.01 and r.box_turned_rad < math.radians(1.0)  # docked, not shoved
    assert r.left_moved_while_held_m < 0.01  # the partner held
    assert r.strategy_eq5_violations == 0 and r.wheel_limit_violations == 0
    assert r.success and r.obstacle_collisions == 0
    assert r.mean_deviation_after_m < 0.005 and r.max_deviation_after_m < 0.01


@pytest.mark.parametrize("seed", [1, 2])
def test_a_spare_docks_with_sensor_noise(seed: int) -> None:
    r = run_pusher_takeover(
        InitialPose(x_m=-3.0, y_m=2.0, theta_rad=0.0), seed, noise=MODERATE_NOISE
    )
    assert r.docked_tick is not None and r.docked_tick <= 200
    assert r.min_partner_gap_m > 0.5 and not r.touched_box_before_dock
    assert r.box_moved_m < 0.01
    assert r.strategy_eq5_violations == 0 and r.wheel_limit_violations == 0
    assert r.success and r.obstacle_collisions == 0
    assert r.mean_deviation_after_m < 0.005


# ---------------------------------------------------------------------- spare → watcher

WATCHER_STARTS = [
    pytest.param(InitialPose(x_m=-3.0, y_m=-2.0, theta_rad=math.pi), id="behind-facing-away"),
    pytest.param(InitialPose(x_m=-2.0, y_m=3.0, theta_rad=0.0), id="behind-left"),
    pytest.param(InitialPose(x_m=0.0, y_m=-3.0, theta_rad=math.pi / 2), id="right"),
]


@pytest.mark.parametrize("start", WATCHER_STARTS)
def test_a_new_watcher_maps_again_from_an_empty_map_and_the_team_delivers(
    start: InitialPose,
) -> None:
    """From an arbitrary pose with an empty map: it drives ahead of the box (the pushers wait:
    no destination is shared until it is there), maps paper_static's obstacle at (1.6, 5),
    0.8 m square, again, and the team delivers."""
    r = run_watcher_takeover(start)
    assert r.ready_tick is not None and r.ready_tick <= 250, r.events
    assert r.box_moved_before_ready_m < 1e-3  # the pushers waited for the new watcher
    on_obstacle = [p for p in r.map_points if abs(p.x_m - 1.6) < 0.5 and abs(p.y_m - 5.0) < 0.5]
    assert len(on_obstacle) >= 20 and len(on_obstacle) == len(r.map_points)
    assert r.success and r.obstacle_collisions == 0
    assert r.strategy_eq5_violations == 0 and r.wheel_limit_violations == 0


@pytest.mark.parametrize(
    "start",
    [
        pytest.param(InitialPose(x_m=-3.0, y_m=-2.0, theta_rad=0.0), id="behind"),
        pytest.param(InitialPose(x_m=1.0, y_m=2.0, theta_rad=math.pi), id="far-side-past-partner"),
    ],
)
def test_a_spare_docks_at_a_formation_facing_another_way(start: InitialPose) -> None:
    """The box and its robots turned 0.8 rad: the dock pose follows the partner's heading."""
    r = run_pusher_takeover(start, scenario=turned("paper_static", 0.8))
    assert r.docked_tick is not None and r.docked_tick <= 250
    assert r.min_partner_gap_m > 0.1 and not r.touched_box_before_dock
    assert r.box_moved_m < 0.01 and r.left_moved_while_held_m < 0.01
    assert r.strategy_eq5_violations == 0 and r.wheel_limit_violations == 0
    assert r.success and r.obstacle_collisions == 0
    assert r.mean_deviation_after_m < 0.005


# two_deaths (paper_static_two_spares): the pair as it stood when the watcher's role went to
# spare_1 (the formation held for the vacancy), and spare_1 where it was when pusher_r's role
# fell vacant: 4 m behind the box.
TWO_DEATHS_PAIR = (mk_pose(2.42, 3.49, 1.41), mk_pose(3.62, 3.31, 1.41))
NEW_WATCHER_AT = mk_pose(-0.7, 2.8, 1.0)
OPEN_SCAN = mk_scan(-math.pi, 2.0 * math.pi / 72, 5.0, (5.0,) * 72)  # nothing in reach
UNSEEN = mk_sighting(False, 0.0, 0.0)


def _takeover_memory_knowing_the_pair() -> WatcherTakeoverMemory:
    out = watcher_takeover_tick(
        WatcherConfig(params=PARAMS, robot=ROBOT, sensors=SensorSpec()), BOX, 200,
        WatcherReadings(mk_pose(-2.0, 1.0, 1.0), OPEN_SCAN, UNSEEN, 0.1),
        watcher_station(TWO_DEATHS_PAIR, BOX, ROBOT.radius_m), TWO_DEATHS_PAIR,
        initial_watcher_takeover_memory(PARAMS),
    )  # fmt: skip
    return out.memory


def test_with_a_pusher_role_vacant_the_new_watchers_station_stays_ahead_of_the_pair() -> None:
    """The role's RoleStation after the award is the new watcher's own pose: it was "at its
    station" at once, 4 m behind the box (two_deaths), and had to scout the whole corridor
    from behind the formation. The station is where the pair last stood at the box."""
    memory = _takeover_memory_knowing_the_pair()
    assert memory.pair == TWO_DEATHS_PAIR
    ahead = watcher_station(TWO_DEATHS_PAIR, BOX, ROBOT.radius_m)
    alone = (TWO_DEATHS_PAIR[0],)  # pusher_2 vacant: one pose
    assert takeover_station(alone, BOX, ROBOT.radius_m, memory, NEW_WATCHER_AT) == ahead
    # A new holder still on its way to the box: its pose says nothing of where the box is.
    on_its_way = (TWO_DEATHS_PAIR[0], mk_pose(-3.0, -1.5, 0.0))
    station = takeover_station(
        on_its_way, BOX, ROBOT.radius_m, memory, NEW_WATCHER_AT, at_box=False
    )
    assert station == ahead
    # Before it ever knew a pair at the box: the RoleStation.
    fresh = initial_watcher_takeover_memory(PARAMS)
    assert takeover_station(alone, BOX, ROBOT.radius_m, fresh, NEW_WATCHER_AT) == NEW_WATCHER_AT


def test_a_new_watcher_routes_round_the_box_where_the_pair_left_it() -> None:
    """With a holder on its way (not at the box), the box's footprint on the route stays where
    the pair left it, not ahead of the midpoint of the partner and the newcomer (two_deaths:
    the new watcher, routed round a box placed there, drove into the real one and turned it
    from 1.41 to 0.80 rad)."""
    from agents.strategy.watcher_takeover import _obstacles

    memory = _takeover_memory_knowing_the_pair()
    on_its_way = (TWO_DEATHS_PAIR[0], mk_pose(-3.0, -1.5, 0.0))
    config = WatcherConfig(params=PARAMS, robot=ROBOT, sensors=SensorSpec())
    out = watcher_takeover_tick(
        config, BOX, 300, WatcherReadings(mk_pose(1.6, 3.2, 0.6), OPEN_SCAN, UNSEEN, 0.1),
        takeover_station(on_its_way, BOX, ROBOT.radius_m, memory, NEW_WATCHER_AT, at_box=False),
        on_its_way, memory, at_box=False,
    )  # fmt: skip
    assert out.memory.pair == TWO_DEATHS_PAIR  # kept, not replaced by the newcomer's pose
    box_footprint = _obstacles(config, BOX, on_its_way, out.memory.pair, out.memory.watcher)[0]
    box_centre = Point(x_m=3.11, y_m=3.98)  # ground truth at the time
    assert inside(box_centre, box_footprint)
