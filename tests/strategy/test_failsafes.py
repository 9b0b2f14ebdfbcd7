"""The agents' fail-safes under sensing faults (issue 13): a withheld own pose is bridged by
dead reckoning for a bounded number of ticks (the pushers' and the watcher's); the box-lost
stop keys on contact, not the fan."""

from __future__ import annotations

import math
from dataclasses import replace

import msgspec

from agents.strategy import (
    PusherConfig,
    PusherMemory,
    WatcherOutput,
    initial_pusher_memory,
    initial_watcher_memory,
    own_pose_estimate,
    pusher_tick,
    watcher_tick,
)
from agents.strategy.dead_reckoning import dead_reckoned
from agents.strategy.geometry import Pose
from agents.strategy.modes import Mode
from agents.strategy.pusher import RESQUARE_BUDGET_S, resquare_turn
from agents.strategy.watcher import WatcherMemory
from agents.strategy.watcher_tick import watcher_pose_estimate
from agents.strategy.wheels import STOPPED, Turn, WheelSpeeds, body_velocity, forward_wheels
from bus_schemas.messages import BoxSensing
from tests.strategy.conftest import PARAMS, ROBOT
from tests.strategy.readings import mk_box
from tests.strategy.test_ticks import CONFIG, ORIGIN, WATCHER, inputs
from tests.strategy.test_ticks import readings as watcher_readings

DT_S = 1.0 / CONFIG.control_hz


def test_dead_reckoning_drives_straight_on_equal_wheels() -> None:
    start = Pose(x_m=1.0, y_m=2.0, theta_rad=math.pi / 2)
    wheels = forward_wheels(ROBOT.phi_max_radps)
    v, _ = body_velocity(wheels, ROBOT)
    moved = dead_reckoned(start, wheels, ROBOT, DT_S)
    assert math.isclose(moved.x_m, 1.0, abs_tol=1e-12)
    assert math.isclose(moved.y_m, 2.0 + v * DT_S)
    assert math.isclose(moved.theta_rad, math.pi / 2)


def test_dead_reckoning_follows_the_arc_of_unequal_wheels() -> None:
    start = Pose(x_m=0.0, y_m=0.0, theta_rad=0.3)
    wheels = WheelSpeeds(2.0, 7.0)  # turning left
    v, omega = body_velocity(wheels, ROBOT)
    x, y, theta = 0.0, 0.0, 0.3
    steps = 10_000
    for _ in range(steps):  # the same motion, integrated finely
        x += v * math.cos(theta) * DT_S / steps
        y += v * math.sin(theta) * DT_S / steps
        theta += omega * DT_S / steps
    moved = dead_reckoned(start, wheels, ROBOT, DT_S)
    assert math.isclose(moved.x_m, x, abs_tol=1e-5) and math.isclose(moved.y_m, y, abs_tol=1e-5)
    assert math.isclose(moved.theta_rad, theta, abs_tol=1e-9)


def _decided(config: PusherConfig, tick: int = 5):  # type: ignore[no-untyped-def]
    """Memory after a normal decision at ``tick`` (measured pose) and its output."""
    return pusher_tick(config, inputs(tick), initial_pusher_memory(config))


def test_a_withheld_own_pose_is_dead_reckoned_not_a_stop() -> None:
    first = _decided(CONFIG)
    assert first.wheels != STOPPED
    estimate = own_pose_estimate(CONFIG, first.memory, 6)
    assert estimate == dead_reckoned(inputs(5).own, first.wheels, ROBOT, DT_S)  # type: ignore[arg-type]
    blind = pusher_tick(CONFIG, inputs(6, own=None), first.memory)
    # The same decision as with the estimate measured.
    seen = pusher_tick(CONFIG, inputs(6, own=estimate), first.memory)
    assert blind.wheels == seen.wheels and blind.wheels != STOPPED
    assert blind.memory.formation == seen.memory.formation
    assert blind.memory.acted_pose is not None and blind.memory.acted_pose.pose == estimate
    assert blind.memory.blind_ticks == 1 and seen.memory.blind_ticks == 0


def test_dead_reckoning_is_bounded_then_the_pusher_stops() -> None:
    memory = _decided(CONFIG).memory
    limit = PARAMS.dead_reckoning_ticks
    assert limit >= 1
    tick = 6
    for _ in range(limit):
        out = pusher_tick(CONFIG, inputs(tick, own=None), memory)
        assert out.wheels != STOPPED
        memory, tick = out.memory, tick + 1
    stopped = pusher_tick(CONFIG, inputs(tick, own=None), memory)
    assert stopped.wheels == STOPPED and stopped.memory is memory
    # Still blind: nothing to carry on from (it did not act at tick-1).
    assert own_pose_estimate(CONFIG, memory, tick + 1) is None
    # A measured pose ends it; the count starts again.
    back = pusher_tick(CONFIG, inputs(tick + 1), memory)
    assert back.wheels != STOPPED and back.memory.blind_ticks == 0
    assert pusher_tick(CONFIG, inputs(tick + 2, own=None), back.memory).wheels != STOPPED


def test_without_dead_reckoning_a_withheld_pose_stops_as_before() -> None:
    config = replace(CONFIG, params=msgspec.structs.replace(PARAMS, dead_reckoning_ticks=0))
    memory = _decided(config).memory
    out = pusher_tick(config, inputs(6, own=None), memory)
    assert out.wheels == STOPPED and out.memory is memory


def test_a_gap_in_its_decisions_is_not_dead_reckoned() -> None:
    memory = _decided(CONFIG).memory  # it acted at tick 5, not at 6
    assert pusher_tick(CONFIG, inputs(7, own=None), memory).wheels == STOPPED


def box_far() -> BoxSensing:
    """The box in the fan, 0.6 m ahead and a little to the left: not at contact distance."""
    return mk_box(-math.pi / 6, math.pi / 15, 1.0, (1.0, 1.0, 0.6, 0.6, 0.6), False)


def _off_contact(memory: PusherMemory, first: int, last: int) -> PusherMemory:
    """Decided every tick from ``first`` to ``last``, the box in the fan off contact."""
    for tick in range(first, last + 1):
        memory = pusher_tick(CONFIG, inputs(tick, box=box_far()), memory).memory
    return memory


def test_a_pusher_driving_off_contact_docks_then_stops_though_the_fan_sees_the_box() -> None:
    memory = _decided(CONFIG, tick=1).memory  # at contact at tick 1
    limit = PARAMS.box_lost_ticks
    near = pusher_tick(CONFIG, inputs(1 + limit, box=box_far()), _off_contact(memory, 2, limit))
    assert near.wheels != STOPPED and near.events == ()  # a short loss of contact is normal
    docking = pusher_tick(CONFIG, inputs(2 + limit, box=box_far()), near.memory)
    assert [e.kind for e in docking.events] == ["box_docking"]
    assert docking.wheels.phi_l_radps < docking.wheels.phi_r_radps  # steers left, at the box
    assert docking.wheels.phi_r_radps == ROBOT.phi_max_radps
    on = _off_contact(docking.memory, 3 + limit, 3 * limit)
    still = pusher_tick(CONFIG, inputs(1 + 3 * limit, box=box_far()), on)
    assert still.wheels != STOPPED and still.events == ()
    stopped = pusher_tick(CONFIG, inputs(2 + 3 * limit, box=box_far()), still.memory)
    assert stopped.wheels == STOPPED and [e.kind for e in stopped.events] == ["box_lost"]


def test_ticks_a_pusher_stood_blind_do_not_count_as_driven_off_contact() -> None:
    """Cut off (no box reading, no decision: memory unchanged) while the others pushed the
    box away: heard again, it drives off contact and docks, not "box lost" by the ticks it
    stood (the hunt's paper_static_3pushers case: parked for good, the team stalled)."""
    memory = _decided(CONFIG, tick=1).memory  # at contact at tick 1
    limit = PARAMS.box_lost_ticks
    for tick in range(2, 2 + 4 * limit):  # blind: withheld fan
        assert pusher_tick(CONFIG, inputs(tick, box=None), memory).memory is memory
    back = 2 + 4 * limit
    heard = pusher_tick(CONFIG, inputs(back, box=box_far()), memory)
    assert heard.wheels != STOPPED and heard.events == ()
    memory = _off_contact(heard.memory, back + 1, back + limit - 1)
    docking = pusher_tick(CONFIG, inputs(back + limit, box=box_far()), memory)
    assert [e.kind for e in docking.events] == ["box_docking"] and not docking.memory.box_lost


def test_a_docking_pusher_at_the_box_again_goes_on_and_says_so() -> None:
    memory = _decided(CONFIG, tick=1).memory
    limit = PARAMS.box_lost_ticks
    memory = _off_contact(memory, 2, 1 + limit)
    docking = pusher_tick(CONFIG, inputs(2 + limit, box=box_far()), memory)
    assert docking.memory.docking
    back = pusher_tick(CONFIG, inputs(3 + limit), docking.memory)
    assert [e.kind for e in back.events] == ["box_docked"] and not back.memory.docking
    normal = pusher_tick(CONFIG, inputs(3 + limit), initial_pusher_memory(CONFIG))
    assert back.wheels == normal.wheels


def spun_far(spun_rad: float, rays: int = 41, fov_rad: float = 2.5) -> BoxSensing:
    """A wide fan behind a box turned ``spun_rad`` counter-clockwise, its face 0.4 m ahead at
    the centre: off contact, and too yawed for an edge (a push at its corner)."""
    increment = fov_rad / rays
    first = -fov_rad / 2.0 + increment / 2.0
    ranges = []
    for k in range(rays):
        angle = first + k * increment
        # The ray's hit on the line depth = 0.55 − lateral·tan(spun) (from the centre).
        depth = 0.55 / (math.cos(angle) + math.sin(angle) * math.tan(spun_rad))
        reach = depth / math.cos(angle) - ROBOT.radius_m
        lateral = depth * math.tan(angle)
        hit = abs(angle) < math.pi / 2 and depth > 0 and abs(lateral) < 0.8 and reach < 1.0
        ranges.append(reach if hit else 1.0)
    return mk_box(first, increment, 1.0, tuple(ranges), False)


def test_a_pusher_re_squaring_to_a_spun_box_is_not_taken_off_contact() -> None:
    """Re-centring on: a pusher whose fan sees the box spun 30° (pusher.resquare_turn) turns
    the pair with it and is neither docked nor stopped, however long it takes; without
    re-centring the same readings dock it, then stop it as before."""
    on = replace(CONFIG, params=msgspec.structs.replace(PARAMS, recentre=True))
    off = replace(CONFIG, params=msgspec.structs.replace(PARAMS, recentre=False))
    view = spun_far(math.radians(30.0))
    limit = PARAMS.box_lost_ticks
    for config, lost in ((on, False), (off, True)):
        memory = _decided(config, tick=1).memory
        kinds: list[str] = []
        for tick in range(2, 4 + 3 * limit):
            out = pusher_tick(config, inputs(tick, box=view), memory)
            memory = out.memory
            kinds += [e.kind for e in out.events]
        assert memory.box_lost is lost and (out.wheels == STOPPED) is lost
        assert ("box_lost" in kinds) is lost and ("box_docking" in kinds) is lost


def test_re_squaring_holds_the_off_contact_clock_for_a_bounded_time_only() -> None:
    """A fan that keeps reading a yaw (a wrong one, or a box that never squares): after
    RESQUARE_BUDGET_S the pusher docks and then stops, as any pusher off contact."""
    on = replace(CONFIG, params=msgspec.structs.replace(PARAMS, recentre=True))
    view = spun_far(math.radians(30.0))
    budget = round(RESQUARE_BUDGET_S * CONFIG.control_hz)
    limit = PARAMS.box_lost_ticks
    memory = _decided(on, tick=1).memory
    kinds: list[tuple[int, str]] = []
    for tick in range(2, 2 + budget + 3 * limit + 2):
        out = pusher_tick(on, inputs(tick, box=view), memory)
        memory = out.memory
        kinds += [(tick, e.kind) for e in out.events]
    # (box_found / box_lost pairs may follow: the front still sees it, as without re-squaring)
    assert [k for _, k in kinds][:2] == ["box_docking", "box_lost"]
    assert kinds[0][0] > 1 + budget  # not before the budget was spent
    assert memory.box_lost and out.wheels == STOPPED


def test_a_few_hits_are_no_face_to_re_square_to() -> None:
    """Three hits at one range (a box seen at the fan's side while docking) fit a slope, but
    they are not a face: no re-squaring (RESQUARE_MIN_HITS)."""
    on = msgspec.structs.replace(PARAMS, recentre=True)
    assert resquare_turn(Mode.TRACK_FORWARD, box_far(), on, ROBOT) is None
    assert resquare_turn(Mode.TRACK_FORWARD, spun_far(math.radians(30.0)), on, ROBOT) is Turn.LEFT


# ---------------------------------------------------------------------- the watcher (issue 13)

WATCHER_DT_S = 0.1


def _watcher_decided(tick: int = 5):  # type: ignore[no-untyped-def]
    """The watcher's output after a normal decision at ``tick`` (measured pose)."""
    return watcher_tick(WATCHER, tick, watcher_readings(), (), initial_watcher_memory(PARAMS))


def _withheld(tick: int, memory: WatcherMemory) -> WatcherOutput:
    return watcher_tick(WATCHER, tick, replace(watcher_readings(), pose=None), (), memory)


def test_a_watcher_with_a_withheld_own_pose_dead_reckons_and_drives_on() -> None:
    first = _watcher_decided()
    assert first.wheels != STOPPED and first.pose == ORIGIN
    estimate = watcher_pose_estimate(WATCHER, first.memory, 6, WATCHER_DT_S)
    assert estimate == dead_reckoned(ORIGIN, first.wheels, ROBOT, WATCHER_DT_S)
    assert estimate != ORIGIN  # it moved on
    blind = _withheld(6, first.memory)
    assert blind.wheels != STOPPED and blind.pose == estimate
    # The same wheels as the decision from that pose measured ...
    seen = watcher_tick(WATCHER, 6, replace(watcher_readings(), pose=estimate), (), first.memory)
    assert blind.wheels == seen.wheels and blind.memory.mode == seen.memory.mode
    # ... but nothing mapped or sighted from the estimate: the shared map is the last tick's.
    assert blind.memory.obstacle_map == first.memory.obstacle_map
    assert blind.memory.destination == first.memory.destination
    assert blind.memory.tick == 6 and blind.memory.blind_ticks == 1


def test_the_watchers_dead_reckoning_is_bounded_then_it_stops() -> None:
    memory = _watcher_decided().memory
    limit = PARAMS.dead_reckoning_ticks
    assert limit >= 1
    tick = 6
    for _ in range(limit):
        out = _withheld(tick, memory)
        assert out.wheels != STOPPED and out.pose is not None
        memory, tick = out.memory, tick + 1
    stopped = _withheld(tick, memory)
    assert stopped.wheels == STOPPED and stopped.memory is memory and stopped.pose is None
    assert stopped.perception.obstacle_points  # it still shares what it knows
    assert watcher_pose_estimate(WATCHER, memory, tick + 1, WATCHER_DT_S) is None  # a gap
    back = watcher_tick(WATCHER, tick + 1, watcher_readings(), (), memory)
    assert back.wheels != STOPPED and back.memory.blind_ticks == 0
    assert _withheld(tick + 2, back.memory).wheels != STOPPED


def test_without_dead_reckoning_the_watcher_stops_on_a_withheld_pose_as_before() -> None:
    config = replace(WATCHER, params=msgspec.structs.replace(PARAMS, dead_reckoning_ticks=0))
    memory = watcher_tick(config, 5, watcher_readings(), (), initial_watcher_memory(PARAMS)).memory
    out = watcher_tick(config, 6, replace(watcher_readings(), pose=None), (), memory)
    assert out.wheels == STOPPED and out.memory is memory


def test_a_restarted_watcher_does_not_dead_reckon_its_first_tick() -> None:
    out = _withheld(5, initial_watcher_memory(PARAMS))
    assert out.wheels == STOPPED and out.pose is None
