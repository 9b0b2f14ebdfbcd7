"""One agent's whole tick: every decision, fail-safes included, lives in the tick functions."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace
from typing import Any

import msgspec

from agents.strategy import (
    HeldPerceptions,
    Mode,
    PusherConfig,
    PusherInputs,
    TimedPose,
    WatcherConfig,
    WatcherReadings,
    initial_pusher_memory,
    initial_watcher_memory,
    pusher_tick,
    watcher_tick,
)
from agents.strategy.formation import initial_formation_state
from agents.strategy.geometry import Point
from agents.strategy.pusher import AGAINST_TURN_BUDGET_S
from agents.strategy.wheels import WheelSpeeds
from bus_schemas.messages import BoxSensing
from tests.strategy.conftest import BOX, PARAMS, ROBOT, SENSORS, SPACING, pushers_at, view
from tests.strategy.readings import mk_box, mk_pose, mk_scan, mk_sighting
from tests.strategy.test_box_edge import face

LEFT, RIGHT = pushers_at(0.0, 0.0, math.pi / 2)
CONFIG = PusherConfig(
    side="left", start_left=LEFT, start_right=RIGHT, params=PARAMS, robot=ROBOT, box=BOX
)
STOP = WheelSpeeds(0.0, 0.0)
AHEAD = view(Point(x_m=0.0, y_m=15.0))  # the truck straight ahead, nothing in the way


def box_ahead() -> BoxSensing:
    return mk_box(-math.pi / 6, math.pi / 15, 1.0, (0.05,) * 5, True)


def no_box() -> BoxSensing:
    return mk_box(-math.pi / 6, math.pi / 15, 1.0, (1.0,) * 5, False)


def both_hold(perception_tick: int, view: object = AHEAD) -> dict[str, Any]:
    """Inputs in which both pushers announced holding ``view`` at ``perception_tick`` only."""
    held = HeldPerceptions(perception_tick)
    return {"perceptions": {perception_tick: view}, "own_held": held, "partner_held": held}


def inputs(tick: int = 5, **changes: object) -> PusherInputs:
    """A pusher at its start, partner fresh, the truck ahead: it should push on."""
    base = PusherInputs(
        tick=tick,
        own=LEFT,
        box=box_ahead(),
        own_previous=LEFT,
        partner=TimedPose(tick - 1, RIGHT),
        partner_gone=False,
        joined_tick=0,
        **both_hold(tick - 2),
    )
    return replace(base, **changes)  # type: ignore[arg-type]


def test_with_fresh_inputs_the_pusher_pushes_on() -> None:
    out = pusher_tick(CONFIG, inputs(), initial_pusher_memory(CONFIG))
    assert out.memory.formation.mode is Mode.TRACK_FORWARD
    assert out.wheels.phi_l_radps > 0.0 and out.wheels.phi_r_radps > 0.0
    assert out.events == ()


def test_a_blind_tick_stops_and_remembers_nothing() -> None:
    memory = initial_pusher_memory(CONFIG)
    for blind in (inputs(own=None), inputs(box=None)):
        out = pusher_tick(CONFIG, blind, memory)
        assert out.wheels == STOP and out.memory is memory


def test_the_first_tick_of_a_restarted_pusher_stops() -> None:
    memory = initial_pusher_memory(CONFIG)
    out = pusher_tick(CONFIG, inputs(rejoining=True), memory)
    assert out.wheels == STOP and out.memory is memory


def test_stale_perception_halts_the_formation() -> None:
    limit = PARAMS.perception_stale_ticks
    tick = limit + 10
    fresh = pusher_tick(
        CONFIG, inputs(tick, **both_hold(tick - 1 - limit)), initial_pusher_memory(CONFIG)
    )
    assert fresh.memory.formation.mode is Mode.TRACK_FORWARD  # exactly the limit old: fresh
    assert fresh.perception_tick == tick - 1 - limit
    stale = pusher_tick(
        CONFIG, inputs(tick, **both_hold(tick - 2 - limit)), initial_pusher_memory(CONFIG)
    )
    assert stale.memory.formation.mode is Mode.STOP and stale.wheels == STOP


def test_no_perception_or_no_destination_yet_halts_the_formation() -> None:
    nothing = HeldPerceptions()
    for missing in (
        inputs(perceptions={}, own_held=nothing, partner_held=nothing),
        inputs(**both_hold(3, view(None))),
    ):
        out = pusher_tick(CONFIG, missing, initial_pusher_memory(CONFIG))
        assert out.memory.formation.mode is Mode.STOP and out.wheels == STOP


def test_a_partner_gone_or_stale_halts_the_formation() -> None:
    limit = PARAMS.partner_stale_ticks
    for lost in (inputs(partner_gone=True), inputs(partner=TimedPose(3 - limit, RIGHT))):
        out = pusher_tick(CONFIG, lost, initial_pusher_memory(CONFIG))
        assert out.memory.formation.mode is Mode.STOP and out.wheels == STOP


def test_losing_the_box_stops_the_pusher_and_says_so_once() -> None:
    memory = initial_pusher_memory(CONFIG)
    memory = pusher_tick(CONFIG, inputs(tick=1), memory).memory
    assert memory.box_seen_tick == 1
    limit = PARAMS.box_lost_ticks
    still = pusher_tick(CONFIG, inputs(tick=1 + limit, box=no_box()), memory)
    assert not still.memory.box_lost and still.wheels != STOP and still.events == ()
    lost = pusher_tick(CONFIG, inputs(tick=2 + limit, box=no_box()), still.memory)
    assert lost.memory.box_lost and lost.wheels == STOP
    assert [e.kind for e in lost.events] == ["box_lost"]
    again = pusher_tick(CONFIG, inputs(tick=3 + limit, box=no_box()), lost.memory)
    assert again.wheels == STOP and again.events == ()
    found = pusher_tick(CONFIG, inputs(tick=4 + limit), again.memory)
    assert not found.memory.box_lost and found.wheels != STOP
    assert [e.kind for e in found.events] == ["box_found"]


def test_the_test_only_weakened_pusher_drives_on_without_the_box() -> None:
    weak = dataclasses.replace(CONFIG, box_lost_stop=False)
    memory = pusher_tick(weak, inputs(tick=1), initial_pusher_memory(weak)).memory
    lost = pusher_tick(weak, inputs(tick=2 + PARAMS.box_lost_ticks, box=no_box()), memory)
    assert lost.memory.box_lost and lost.wheels != STOP  # noticed, and not stopped
    assert [e.kind for e in lost.events] == ["box_lost"]


def test_a_pusher_that_never_saw_the_box_counts_from_the_tick_it_joined() -> None:
    memory = initial_pusher_memory(CONFIG)
    limit = PARAMS.box_lost_ticks
    joined = 30
    out = pusher_tick(CONFIG, inputs(tick=joined + limit, box=no_box(), joined_tick=joined), memory)
    assert not out.memory.box_lost
    out = pusher_tick(
        CONFIG, inputs(tick=joined + limit + 1, box=no_box(), joined_tick=joined), memory
    )
    assert out.memory.box_lost


def test_a_restarted_partner_makes_both_start_from_the_initial_formation() -> None:
    memory = initial_pusher_memory(CONFIG)
    busy = replace(memory, formation=replace(memory.formation, mode=Mode.AVOID_PASS))
    # The partner came back, but no state of its new life for tick-1 has arrived yet: go on.
    waiting = pusher_tick(CONFIG, inputs(partner_returns=1), busy)
    assert waiting.memory.synced_returns == 0
    # Its new life is seen: re-formed from the start postures, once.
    out = pusher_tick(CONFIG, inputs(partner_returns=1, partner_new_life=True), busy)
    assert out.memory.synced_returns == 1
    fresh = pusher_tick(CONFIG, inputs(), replace(initial_pusher_memory(CONFIG), synced_returns=1))
    assert out.memory.formation == fresh.memory.formation
    assert waiting.memory.formation.mode is Mode.AVOID_PASS  # not re-formed before it is seen


def test_at_tick_zero_the_start_postures_stand_in() -> None:
    start = inputs(
        tick=0, own_previous=None, partner=None, perceptions={}, own_held=HeldPerceptions(),
        partner_held=None,
    )  # fmt: skip
    out = pusher_tick(CONFIG, start, initial_pusher_memory(CONFIG))
    # Fresh partner (the start posture is known), but no perception yet: halt, not a fault.
    assert out.memory.formation.mode is Mode.STOP
    assert out.memory.formation.spacing_m == initial_formation_state(LEFT, RIGHT).spacing_m
    assert out.perception_tick is None


# ---------------------------------------------------------------------- the watcher

WATCHER = WatcherConfig(params=PARAMS, robot=ROBOT, sensors=SENSORS)
ORIGIN = mk_pose(0.0, 0.0, math.pi / 2)


def readings(seen: bool = True) -> WatcherReadings:
    scan = mk_scan(-math.pi, math.pi / 2, 5.0, (5.0, 5.0, 2.0, 5.0))  # one hit 2 m ahead
    return WatcherReadings(ORIGIN, scan, mk_sighting(seen, 10.0, 0.0), 0.1)


def test_the_watcher_maps_sees_and_drives() -> None:
    out = watcher_tick(WATCHER, 0, readings(), (), initial_watcher_memory(PARAMS))
    assert out.perception.destination is not None
    assert out.perception.obstacle_points  # the hit is mapped and shared
    assert out.mode == str(out.memory.mode)


def test_a_blind_watcher_stops_and_still_shares_what_it_knows() -> None:
    known = watcher_tick(WATCHER, 0, readings(), (), initial_watcher_memory(PARAMS)).memory
    out = watcher_tick(WATCHER, 1, None, (), known)
    assert out.wheels == STOP and out.memory is known
    assert out.perception.obstacle_points and out.perception.destination is not None


def test_the_watcher_holds_while_a_pusher_is_gone_and_keeps_mapping() -> None:
    out = watcher_tick(WATCHER, 0, readings(), ("pusher_l",), initial_watcher_memory(PARAMS))
    assert out.wheels == STOP
    assert out.mode == "hold (pusher_l gone)"
    assert out.perception.obstacle_points  # it mapped this tick all the same


def test_a_recentring_turn_against_a_tracking_turn_has_a_budget_per_turn() -> None:
    """The truck to the right (Eq. (15): TurnR) and the box slid 12 cm to the left: the pair
    turns left to slide it back for AGAINST_TURN_BUDGET_S of the tracking turn, then turns
    right as Eq. (15) says however long the offset lasts (a box that will not slide back must
    not keep the formation from the truck)."""
    truck_right = view(Point(x_m=8.0, y_m=2.0))
    slid_left = face("left", (BOX.width_m - SPACING) / 2.0 + 0.12)
    config = replace(CONFIG, params=msgspec.structs.replace(PARAMS, recentre=True))
    memory = initial_pusher_memory(config)
    turned_left: list[bool] = []
    for tick in range(5, 85):
        out = pusher_tick(
            config, inputs(tick, box=slid_left, **both_hold(tick - 2, truck_right)), memory
        )
        memory = out.memory
        if memory.formation.mode is Mode.TRACK_TURN_R:
            turned_left.append(out.wheels.phi_r_radps > out.wheels.phi_l_radps)
    budget = int(AGAINST_TURN_BUDGET_S * CONFIG.control_hz)
    assert len(turned_left) > budget + 20
    assert turned_left == [True] * budget + [False] * (len(turned_left) - budget)
