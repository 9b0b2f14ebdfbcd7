"""Both pushers decide from the newest perception both announced holding (agreement.py)."""

from __future__ import annotations

import math
from dataclasses import replace

from hypothesis import given
from hypothesis import strategies as st

from agents.strategy import (
    HELD_WINDOW_TICKS,
    HeldPerceptions,
    Mode,
    PusherConfig,
    PusherInputs,
    PusherMemory,
    TimedPose,
    agreed_perception_tick,
    held_perceptions,
    initial_pusher_memory,
    perception_tick_to_use,
    pusher_tick,
)
from agents.strategy.geometry import Point
from tests.strategy.conftest import BOX, PARAMS, ROBOT, pushers_at, view
from tests.strategy.readings import mk_box

TICKS = st.frozensets(st.integers(min_value=0, max_value=80), max_size=40)


def test_an_announcement_says_the_newest_and_the_window_below_it() -> None:
    held = held_perceptions([10, 9, 7, 10])
    assert (held.newest_tick, held.mask) == (10, 0b101)  # 9: bit 0, 7: bit 2
    assert list(held.ticks()) == [10, 9, 7]
    assert held.holds(7) and not held.holds(8) and not held.holds(11)
    far = held_perceptions([100, 100 - HELD_WINDOW_TICKS, 99 - HELD_WINDOW_TICKS])
    assert list(far.ticks()) == [100, 100 - HELD_WINDOW_TICKS]  # beyond the window: not said
    assert held_perceptions([]) == HeldPerceptions() and list(HeldPerceptions().ticks()) == []


@given(TICKS)
def test_an_announcement_round_trips_what_it_covers(ticks: frozenset[int]) -> None:
    held = held_perceptions(ticks)
    covered = {t for t in ticks if t >= max(ticks, default=0) - HELD_WINDOW_TICKS}
    assert set(held.ticks()) == covered
    assert all(held.holds(t) == (t in covered) for t in range(-2, 90))


@given(TICKS, TICKS)
def test_both_pick_the_same_newest_tick_both_hold(a: frozenset[int], b: frozenset[int]) -> None:
    own, partner = held_perceptions(a), held_perceptions(b)
    mine = agreed_perception_tick(own, partner, partner_current=True)
    theirs = agreed_perception_tick(partner, own, partner_current=True)
    assert mine == theirs
    common = set(own.ticks()) & set(partner.ticks())
    assert mine == max(common, default=None)


def test_with_loss_the_one_that_has_more_waits_for_the_other() -> None:
    left = held_perceptions([8, 7, 6])
    right = held_perceptions([7, 6])  # lost 8
    assert agreed_perception_tick(left, right, partner_current=True) == 7
    assert agreed_perception_tick(right, left, partner_current=True) == 7
    assert agreed_perception_tick(left, held_perceptions([5]), partner_current=True) is None


def test_without_the_partners_state_of_last_tick_the_newer_ticks_count_as_held() -> None:
    own = held_perceptions([9, 8, 6])
    older = held_perceptions([7, 6])  # the partner's state of two ticks ago
    assert agreed_perception_tick(own, older, partner_current=False) == 9  # own newest
    assert agreed_perception_tick(held_perceptions([6, 5]), older, partner_current=False) == 6
    assert agreed_perception_tick(own, None, partner_current=False) == 9
    assert agreed_perception_tick(HeldPerceptions(), older, partner_current=False) is None


def test_when_no_perception_both_hold_is_fresh_each_falls_back_to_its_own_newest() -> None:
    limit = PARAMS.perception_stale_ticks
    tick = 100
    common = tick - 1 - limit  # exactly the limit old: still fresh
    own = held_perceptions([tick - 2, common])
    partner = held_perceptions([tick - 3, common])
    assert perception_tick_to_use(tick, own, partner, True, limit, True).tick == common
    # One tick later the common one is stale: both fall back at the same tick, each alone.
    assert perception_tick_to_use(tick + 1, own, partner, True, limit, True).tick == tick - 2
    assert perception_tick_to_use(tick + 1, partner, own, True, limit, True).tick == tick - 3
    assert not perception_tick_to_use(tick + 1, own, partner, True, limit, True).agreed
    # Not before they have started: both wait for a perception both hold.
    assert perception_tick_to_use(tick + 1, own, partner, True, limit, False).tick is None
    assert perception_tick_to_use(tick, HeldPerceptions(), partner, True, limit, True).tick is None


# ---------------------------------------------------------------------- in the tick

LEFT, RIGHT = pushers_at(0.0, 0.0, math.pi / 2)
SIDES = {
    side: PusherConfig(
        side=side, start_left=LEFT, start_right=RIGHT, params=PARAMS, robot=ROBOT, box=BOX
    )
    for side in ("left", "right")
}
BOX_AHEAD = mk_box(-math.pi / 6, math.pi / 15, 1.0, (0.05,) * 5, True)
OLD = view(Point(x_m=0.0, y_m=15.0))  # truck ahead: push forward
NEW = view(Point(x_m=-6.0, y_m=6.0))  # truck ahead on the left: turn left


def pushing(side: str) -> PusherMemory:
    start = initial_pusher_memory(SIDES[side])
    return replace(start, formation=replace(start.formation, mode=Mode.TRACK_FORWARD))


def test_two_pushers_that_lost_different_perceptions_decide_the_same() -> None:
    """The left one also holds tick 8 (turn left), the right one lost it: both use tick 7."""
    held = {"left": {7: OLD, 8: NEW}, "right": {7: OLD}}
    announced = {side: held_perceptions(views) for side, views in held.items()}
    outs = {}
    for side, partner in (("left", "right"), ("right", "left")):
        own_pose, partner_pose = (LEFT, RIGHT) if side == "left" else (RIGHT, LEFT)
        inputs = PusherInputs(
            tick=10, own=own_pose, box=BOX_AHEAD, own_previous=own_pose,
            partner=TimedPose(9, partner_pose), partner_gone=False, joined_tick=0,
            perceptions=held[side], own_held=announced[side], partner_held=announced[partner],
        )  # fmt: skip
        outs[side] = pusher_tick(SIDES[side], inputs, pushing(side))
    assert outs["left"].perception_tick == outs["right"].perception_tick == 7
    assert outs["left"].memory.formation == outs["right"].memory.formation
    assert outs["left"].memory.formation.mode is Mode.TRACK_FORWARD
    # Deciding from its own newest, the left one would have turned alone.
    alone = PusherInputs(
        tick=10, own=LEFT, box=BOX_AHEAD, own_previous=LEFT, partner=TimedPose(9, RIGHT),
        partner_gone=False, joined_tick=0, perceptions=held["left"],
        own_held=announced["left"], partner_held=announced["left"],
    )  # fmt: skip
    turned = pusher_tick(SIDES["left"], alone, pushing("left"))
    assert turned.memory.formation.mode is Mode.TRACK_TURN_L
