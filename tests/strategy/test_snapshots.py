"""The snapshots a pusher steps when the partner's states come late (agents/strategy/snapshots.py):
every tick in order, the confirmed chain the same at both pushers, the late part predicted."""

from __future__ import annotations

import math
from dataclasses import replace

from agents.strategy import (
    HeldPerceptions,
    Mode,
    PusherConfig,
    PusherInputs,
    PusherMemory,
    StateRecord,
    TimedPose,
    initial_pusher_memory,
    pusher_tick,
)
from agents.strategy.formation import FormationState, initial_formation_state
from agents.strategy.geometry import Point, Pose, to_local
from agents.strategy.pusher_tick import LATE_STATE_WAIT_S
from agents.strategy.snapshots import (
    PairModel,
    model_pair,
    placed,
    predicted_pose,
    snapshot_plan,
)
from tests.strategy.conftest import BOX, PARAMS, ROBOT, pushers_at, view
from tests.strategy.readings import mk_box

LEFT, RIGHT = pushers_at(0.0, 0.0, math.pi / 2)
SIDES = {
    side: PusherConfig(
        side=side, start_left=LEFT, start_right=RIGHT, params=PARAMS, robot=ROBOT, box=BOX
    )
    for side in ("left", "right")
}
AHEAD = view(Point(x_m=0.0, y_m=15.0))
BOX_AHEAD = mk_box(-math.pi / 6, math.pi / 15, 1.0, (0.05,) * 5, True)
WAIT = round(LATE_STATE_WAIT_S * 10)


def record(pose: Pose, tick: int) -> StateRecord:
    """A state of ``tick``: the pose, and every perception up to tick−1 held."""
    return StateRecord(pose, HeldPerceptions(tick - 1, (1 << 32) - 1))


def walk(start: Pose, tick: int, step_m: float = 0.04) -> Pose:
    """``start`` driven ``tick`` ticks straight ahead."""
    c, s = math.cos(start.theta_rad), math.sin(start.theta_rad)
    return Pose(x_m=start.x_m + c * step_m * tick, y_m=start.y_m + s * step_m * tick,
                theta_rad=start.theta_rad)  # fmt: skip


def plan(tick: int, confirmed: int, partner_ticks: range | list[int]):  # type: ignore[no-untyped-def]
    own = {t: record(walk(LEFT, t), t) for t in range(tick)}
    partner = {t: record(walk(RIGHT, t), t) for t in partner_ticks}
    return snapshot_plan(
        tick, confirmed, own, partner, wait_ticks=WAIT, stale_ticks=20, partner_gone=False
    )


def test_nothing_late_is_one_complete_snapshot_of_the_tick_before() -> None:
    found = plan(10, 8, range(10))
    assert [s.tick for s in found.confirm] == [9] and found.predict == ()
    assert found.confirm[0].partner_current


def test_late_states_confirm_the_complete_ticks_and_predict_the_rest_in_order() -> None:
    found = plan(10, 4, range(7))  # the partner's states of 7, 8, 9 are still out
    assert [s.tick for s in found.confirm] == [5, 6]
    assert [s.tick for s in found.predict] == [7, 8, 9]
    assert all(not s.partner_current and s.partner_tick == 6 for s in found.predict)
    assert all(s.partner_ok for s in found.predict)


def test_a_state_missing_longer_than_the_wait_is_taken_as_lost() -> None:
    ticks = [t for t in range(10) if t != 9 - WAIT]  # one lost, the ones after it came
    found = plan(10, 9 - WAIT - 1, ticks)
    assert [s.tick for s in found.confirm] == list(range(9 - WAIT, 10))
    assert not found.confirm[0].partner_current and found.predict == ()
    # One tick less late, it is still waited for: what came after it waits with it.
    found = plan(10, 9 - WAIT, [t for t in range(10) if t != 10 - WAIT])
    assert found.confirm == () and found.predict[0].tick == 10 - WAIT


def test_a_rigid_prediction_keeps_the_relative_pose() -> None:
    own_then, partner_then = LEFT, RIGHT
    own_now = Pose(x_m=1.0, y_m=2.0, theta_rad=0.3)
    guess = predicted_pose(partner_then, own_then, own_now)
    before = to_local(own_then, Point(x_m=partner_then.x_m, y_m=partner_then.y_m))
    after = to_local(own_now, Point(x_m=guess.x_m, y_m=guess.y_m))
    assert math.isclose(before.x_m, after.x_m, abs_tol=1e-12)
    assert math.isclose(before.y_m, after.y_m, abs_tol=1e-12)
    relative = guess.theta_rad - own_now.theta_rad
    assert math.isclose(relative, RIGHT.theta_rad - LEFT.theta_rad, abs_tol=1e-12)


def test_the_pair_model_mirrors_the_formation_feedback_a_rigid_one_freezes() -> None:
    """The left pusher is turned 20 mrad right of its partner: the law turns both towards each
    other, so the modelled heading difference shrinks (a rigid prediction would keep it)."""
    left = Pose(x_m=LEFT.x_m, y_m=LEFT.y_m, theta_rad=LEFT.theta_rad - 0.02)
    formation = replace(
        initial_formation_state(left, RIGHT), mode=Mode.TRACK_FORWARD, previous=Mode.TRACK_FORWARD
    )
    model = model_pair(PairModel(0, 0, left, RIGHT), 4, formation, "left", BOX_AHEAD,
                       PARAMS, ROBOT, BOX, 0.1)  # fmt: skip
    assert model.tick == 4
    assert abs(model.own.theta_rad - model.partner.theta_rad) < 0.02 - 1e-4
    assert model.partner.theta_rad < RIGHT.theta_rad  # it turned towards the left pusher
    # Placed on the own measured pose: the relative pose the model predicts.
    guess = placed(model, model.own)
    assert guess == model.partner


def _inputs(side: str, tick: int, partner_ticks: set[int]) -> PusherInputs:
    own_start, partner_start = (LEFT, RIGHT) if side == "left" else (RIGHT, LEFT)
    own = {t: record(walk(own_start, t), t) for t in range(tick)}
    theirs = {t: record(walk(partner_start, t), t) for t in partner_ticks if t < tick}
    newest = max(theirs, default=None)
    return PusherInputs(
        tick=tick, own=walk(own_start, tick), box=BOX_AHEAD,
        own_previous=own[tick - 1].pose if tick else None,
        partner=None if newest is None else TimedPose(newest, theirs[newest].pose),
        partner_gone=False, joined_tick=0, perceptions={t: AHEAD for t in range(tick)},
        own_held=own[tick - 1].held if tick else HeldPerceptions(),
        partner_held=None if newest is None else theirs[newest].held,
        own_states=own, partner_states=theirs,
    )  # fmt: skip


def _confirmed_by_tick(side: str, delay_of: dict[int, int]) -> dict[int, FormationState]:
    """Run one pusher over 25 ticks, its partner's state of t arriving at t + 1 + delay_of[t];
    its confirmed formation after each snapshot tick."""
    memory: PusherMemory = initial_pusher_memory(SIDES[side])
    found: dict[int, FormationState] = {}
    for tick in range(25):
        arrived = {t for t in range(tick) if t + 1 + delay_of.get(t, 0) <= tick}
        memory = pusher_tick(SIDES[side], _inputs(side, tick, arrived), memory).memory
        assert memory.confirmed is not None
        found[memory.confirmed.tick] = memory.confirmed.formation
    return found


def test_two_pushers_with_different_delays_confirm_the_same_formation_states() -> None:
    """The left one gets the right's states 1-3 ticks late, the right one the left's 0-4 late,
    in no common pattern: their confirmed formations of each snapshot tick are equal."""
    left = _confirmed_by_tick("left", {t: 1 + t % 3 for t in range(25)})
    right = _confirmed_by_tick("right", {t: (t * 7) % 5 for t in range(25)})
    common = sorted(left.keys() & right.keys())
    assert len(common) >= 10
    assert all(left[t] == right[t] for t in common)
    assert left[common[-1]].mode is Mode.TRACK_FORWARD


def test_without_the_partner_states_in_order_the_pushers_would_part() -> None:
    """The same delays, each stepping its own newest pair (what the shell handed in before):
    the confirmed formations of the same tick differ (the filtered shape, at least)."""

    def newest_only(side: str, delay_of: dict[int, int]) -> dict[int, FormationState]:
        memory: PusherMemory = initial_pusher_memory(SIDES[side])
        found: dict[int, FormationState] = {}
        for tick in range(25):
            arrived = {t for t in range(tick) if t + 1 + delay_of.get(t, 0) <= tick}
            inputs = replace(_inputs(side, tick, arrived), own_states={}, partner_states={})
            memory = pusher_tick(SIDES[side], inputs, replace(memory, confirmed=None)).memory
            found[tick - 1] = memory.formation
        return found

    left = newest_only("left", {t: 1 + t % 3 for t in range(25)})
    right = newest_only("right", {t: (t * 7) % 5 for t in range(25)})
    assert any(left[t] != right[t] for t in sorted(left.keys() & right.keys()))
