"""No spare left (issue 14): the pushers go on with the last map only while the corridor ahead
is clear and was within the lost watcher's last view, the target static and the map young
enough, else stop and say why; pusher_tick carries the verdict, and the role core's renewals
say when the team is without a watcher and a spare (agents/roles/unfilled.py)."""

from __future__ import annotations

import math

import pytest

from agents.roles.unfilled import Said, unfilled, unfilled_for_good, unfilled_roles
from agents.strategy.agreement import HeldPerceptions
from agents.strategy.degraded import (
    MAP_MAX_AGE_S,
    DegradedVerdict,
    LastWatch,
    StopSaid,
    degraded_verdict,
    final_stop_ticks,
    stopping_distance_m,
    team_stopped_for_good,
)
from agents.strategy.geometry import Point, Pose
from agents.strategy.mapping import PerceptionView
from agents.strategy.modes import Mode
from agents.strategy.pusher_tick import (
    DEGRADED_GO_EVENT,
    STALLED_EVENT,
    STOPPED_FOR_GOOD_EVENT,
    PusherConfig,
    PusherInputs,
    PusherMemory,
    PusherOutput,
    TimedPose,
    degraded_event,
    initial_pusher_memory,
    pusher_tick,
)
from agents.strategy.wheels import STOPPED
from bus_schemas.roles import SPARE
from tests.strategy.conftest import BOX, PARAMS, ROBOT, SENSORS, pushers_at, view
from tests.strategy.readings import mk_box, mk_pose

LEFT, RIGHT = pushers_at(0.0, 0.0)  # heading +x: the box's front edge at x = 0.95
DEST = Point(x_m=10.0, y_m=0.0)
NEAR_WATCHER = mk_pose(2.0, 0.0, 0.0)


def _verdict(
    *points: Point,
    watcher: Pose | None = NEAR_WATCHER,
    dest: Point | None = DEST,
    age_ticks: int = 0,
    moving_mps: float = 0.0,
) -> DegradedVerdict:
    perception = view(dest, *points)
    perception = PerceptionView(dest, moving_mps, 0.0, perception.obstacle_points)
    return degraded_verdict(
        perception, LEFT, RIGHT, watcher, SENSORS.lidar_range_m, BOX, ROBOT, PARAMS, 10,
        age_ticks=age_ticks,
    )  # fmt: skip


def test_the_stopping_distance_is_two_ticks_at_top_speed() -> None:
    assert abs(stopping_distance_m(ROBOT, 10) - 0.08) < 1e-12


def test_a_clear_mapped_corridor_lets_the_pushers_go_on() -> None:
    verdict = _verdict(Point(x_m=1.5, y_m=2.0))  # beside the corridor: not in the way
    assert verdict.go and degraded_event(verdict).kind == DEGRADED_GO_EVENT


def test_a_mapped_point_in_the_corridor_stops_them_and_says_why() -> None:
    verdict = _verdict(Point(x_m=1.3, y_m=0.5))
    assert not verdict.go and "mapped obstacle" in verdict.reason
    assert degraded_event(verdict).kind == STALLED_EVENT


def test_beyond_the_watchers_last_view_they_stop() -> None:
    verdict = _verdict(watcher=mk_pose(-6.0, 0.0, 0.0))
    assert not verdict.go and "not mapped" in verdict.reason


def test_without_a_destination_or_a_last_watcher_pose_they_stop() -> None:
    assert not _verdict(dest=None).go
    assert not _verdict(watcher=None).go


def test_a_moving_target_stops_them_the_last_map_cannot_follow_it() -> None:
    verdict = _verdict(moving_mps=0.2)
    assert not verdict.go and "target moves" in verdict.reason
    assert _verdict(moving_mps=0.0).go


def test_a_map_older_than_the_limit_stops_them() -> None:
    limit = int(MAP_MAX_AGE_S * 10)
    assert _verdict(age_ticks=limit).go
    verdict = _verdict(age_ticks=limit + 1)
    assert not verdict.go and "old" in verdict.reason


# ---------------------------------------------------------------------- unfilled roles

CAPS = {
    "watcher": frozenset({"watch"}),
    "pusher_r": frozenset({"push"}),
    "spare_1": frozenset({"watch", "push"}),
    "spare_p": frozenset({"push"}),
}
GRACE = 40


def test_a_silent_holder_with_no_spare_leaves_its_role_unfilled() -> None:
    # The holder said it at tick 10: at tick 50 that is exactly the grace, still held.
    said = {"watcher": Said(10, "watcher"), "pusher_r": Said(49, "pusher_2")}
    assert unfilled("watcher", said, CAPS, 50, GRACE) is False
    assert unfilled("watcher", said, CAPS, 51, GRACE) is True
    assert unfilled_roles(("pusher_2", "watcher"), said, CAPS, 51, GRACE) == ("watcher",)


def test_a_spare_able_to_hold_it_makes_it_fillable_one_that_is_not_does_not() -> None:
    base = {"watcher": Said(0, "watcher"), "pusher_r": Said(99, "pusher_2")}
    with_spare = {**base, "spare_1": Said(99, SPARE)}
    assert unfilled("watcher", with_spare, CAPS, 100, GRACE) is False
    push_only = {**base, "spare_p": Said(99, SPARE)}
    assert unfilled("watcher", push_only, CAPS, 100, GRACE) is True
    assert unfilled("pusher_1", push_only, CAPS, 100, GRACE) is False
    silent_spare = {**base, "spare_1": Said(10, SPARE)}  # lost too
    assert unfilled("watcher", silent_spare, CAPS, 100, GRACE) is True
    busy = {**base, "spare_1": Said(99, "pusher_1")}  # holds another role: it does not bid
    assert unfilled("watcher", busy, CAPS, 100, GRACE) is True


def test_nothing_is_unfilled_within_the_first_grace_period() -> None:
    assert unfilled("watcher", {"watcher": None}, CAPS, GRACE, GRACE) is False
    assert unfilled("watcher", {"watcher": None}, CAPS, GRACE + 1, GRACE) is True


def test_unfilled_for_good_only_once_everyone_who_could_fill_it_has_ended() -> None:
    said = {"watcher": Said(10, "watcher"), "pusher_r": Said(99, "pusher_2")}
    assert unfilled_for_good("watcher", said, CAPS, 100, GRACE, ended={"watcher"})
    assert not unfilled_for_good("watcher", said, CAPS, 100, GRACE, ended=set())  # may be back
    assert not unfilled_for_good("watcher", said, CAPS, 50, GRACE, ended={"watcher"})  # held
    # A spare behind a cut link is silent, not gone: it may come back and bid.
    cut = {**said, "spare_1": Said(10, SPARE)}
    assert unfilled("watcher", cut, CAPS, 100, GRACE)
    assert not unfilled_for_good("watcher", cut, CAPS, 100, GRACE, ended={"watcher"})
    assert unfilled_for_good("watcher", cut, CAPS, 100, GRACE, ended={"watcher", "spare_1"})
    # Silent robots that cannot watch, or that hold another role, do not keep it open.
    others = {**said, "spare_p": Said(10, SPARE), "spare_1": Said(10, "pusher_1")}
    assert unfilled_for_good("watcher", others, CAPS, 100, GRACE, ended={"watcher"})


# ---------------------------------------------------------------------- the team stopped for good

HOLDERS: dict[str, str | None] = {"pusher_1": "pusher_l", "pusher_2": "pusher_r"}


def test_the_team_stopped_for_good_once_every_pusher_says_so_the_earliest_reason() -> None:
    said = {"pusher_l": StopSaid(340, True, "why l"), "pusher_r": StopSaid(339, True, "why r")}
    assert team_stopped_for_good(HOLDERS, said) == "why r"
    assert team_stopped_for_good(HOLDERS, {"pusher_l": said["pusher_l"]}) is None


def test_a_pusher_going_on_again_takes_its_stop_for_good_back() -> None:
    said = {"pusher_l": StopSaid(340, True, "why"), "pusher_r": StopSaid(345, False)}
    assert team_stopped_for_good(HOLDERS, said) is None


def test_a_pusher_role_without_a_holder_is_not_a_team_stopped_for_good() -> None:
    said = {"pusher_l": StopSaid(340, True, "why")}
    assert team_stopped_for_good({"pusher_1": "pusher_l", "pusher_2": None}, said) is None
    assert team_stopped_for_good({}, said) is None


# ---------------------------------------------------------------------- pusher_tick's hook

OLD = 0  # the lost watcher's last perception
NOW = 300  # 30 s later: long past the 2 s stale limit


def _config() -> PusherConfig:
    return PusherConfig("left", LEFT, RIGHT, PARAMS, ROBOT, BOX)


def _degraded_inputs(tick: int, last: LastWatch | None, *points: Point) -> PusherInputs:
    box = mk_box(-math.radians(24.0), math.radians(12.0), 1.0, [0.0] * 5, True)
    held = HeldPerceptions(OLD, 0)
    return PusherInputs(
        tick=tick, own=LEFT, box=box, own_previous=LEFT, partner=TimedPose(tick - 1, RIGHT),
        partner_gone=False, joined_tick=0, perceptions={OLD: view(DEST, *points)},
        own_held=held, partner_held=held, no_watcher=last,
    )  # fmt: skip


def _run(last: LastWatch | None, *points: Point, ticks: int = 3) -> list[PusherOutput]:
    config = _config()
    memory: PusherMemory = initial_pusher_memory(config)
    outs = []
    for tick in range(NOW, NOW + ticks):
        out = pusher_tick(config, _degraded_inputs(tick, last, *points), memory)
        memory = out.memory
        outs.append(out)
    return outs


def test_with_a_watcher_to_come_a_stale_perception_halts_the_pair() -> None:
    outs = _run(None)
    assert all(o.wheels == STOPPED and o.events == () for o in outs)
    assert outs[-1].memory.formation.mode is Mode.STOP


def test_no_watcher_no_spare_the_pair_goes_on_with_the_last_map_and_says_so_once() -> None:
    outs = _run(LastWatch(NEAR_WATCHER, SENSORS.lidar_range_m))
    kinds = [e.kind for o in outs for e in o.events if e.kind in (DEGRADED_GO_EVENT, STALLED_EVENT)]
    assert kinds == [DEGRADED_GO_EVENT]
    assert outs[-1].perception_tick == OLD
    assert any(o.wheels != STOPPED for o in outs)
    assert outs[-1].memory.formation.mode is not Mode.STOP


@pytest.mark.parametrize(
    ("last", "points", "why"),
    [
        pytest.param(LastWatch(mk_pose(-6.0, 0.0, 0.0), 5.0), (), "not mapped", id="unmapped"),
        pytest.param(
            LastWatch(NEAR_WATCHER, 5.0), (Point(x_m=1.3, y_m=0.2),), "mapped obstacle",
            id="obstacle-ahead",
        ),
    ],
)  # fmt: skip
def test_no_watcher_no_spare_and_unsafe_the_pair_stops_and_says_why(
    last: LastWatch, points: tuple[Point, ...], why: str
) -> None:
    outs = _run(last, *points)
    assert all(o.wheels == STOPPED for o in outs)
    stalls = [e for o in outs for e in o.events if e.kind == STALLED_EVENT]
    assert len(stalls) == 1 and why in stalls[0].detail
    assert outs[-1].memory.degraded_go is False


UNMAPPED = LastWatch(mk_pose(-6.0, 0.0, 0.0), 5.0)
MAPPED = LastWatch(NEAR_WATCHER, 5.0)


def _run_through(lasts: list[LastWatch]) -> list[PusherOutput]:
    """pusher_tick over consecutive ticks, the lost watcher's last view at each as given."""
    config = _config()
    memory: PusherMemory = initial_pusher_memory(config)
    outs = []
    for tick, last in enumerate(lasts, start=NOW):
        out = pusher_tick(config, _degraded_inputs(tick, last), memory)
        memory = out.memory
        outs.append(out)
    return outs


def _for_good(outs: list[PusherOutput]) -> list[tuple[int, str]]:
    return [(i, e.detail) for i, o in enumerate(outs) for e in o.events
            if e.kind == STOPPED_FOR_GOOD_EVENT]  # fmt: skip


def test_a_degraded_stop_held_final_stop_s_is_announced_for_good_once_with_its_first_reason() -> (
    None
):
    n = final_stop_ticks(10)
    assert n == 10
    outs = _run_through([UNMAPPED] * (n + 5))
    (stall,) = [e for o in outs for e in o.events if e.kind == STALLED_EVENT]
    assert _for_good(outs) == [(n - 1, stall.detail)]


def test_a_degraded_pause_that_goes_on_again_is_not_for_good_and_counts_afresh() -> None:
    n = final_stop_ticks(10)
    outs = _run_through([UNMAPPED] * (n - 1) + [MAPPED] * 3 + [UNMAPPED] * (n - 1))
    said = (DEGRADED_GO_EVENT, STALLED_EVENT, STOPPED_FOR_GOOD_EVENT)
    kinds = [e.kind for o in outs for e in o.events if e.kind in said]
    assert kinds.count(DEGRADED_GO_EVENT) == 1 and kinds.count(STALLED_EVENT) == 2
    assert _for_good(outs) == []
    assert outs[-1].memory.degraded_stops == n - 1


# ---------------------------------------------------------------------- a watchdog stall for good


def test_a_team_stalled_for_good_needs_every_pusher_stalled_not_merely_stopped() -> None:
    stalled = {
        "pusher_l": StopSaid(130, True, "avoid_turn_r: blocked", stalled=True),
        "pusher_r": StopSaid(130, True, "avoid_turn_r: blocked", stalled=True),
    }
    assert team_stopped_for_good(HOLDERS, stalled, stalled=True) == "avoid_turn_r: blocked"
    assert team_stopped_for_good(HOLDERS, stalled) == "avoid_turn_r: blocked"  # final as well
    degraded = {**stalled, "pusher_r": StopSaid(131, True, "no watcher, no spare: not mapped")}
    assert team_stopped_for_good(HOLDERS, degraded, stalled=True) is None
    assert team_stopped_for_good(HOLDERS, {"pusher_l": stalled["pusher_l"]}, stalled=True) is None


def _stalled_run(ticks: int, halt_at: int | None = None) -> list[PusherOutput]:
    """pusher_tick over ``ticks`` decisions of a formation the watchdog has stalled (the state
    as formation_step leaves it); ``halt_at``: that decision's perception is stale (STOP)."""
    from agents.strategy.formation import FormationState

    config = _config()
    stall = FormationState(Mode.STALLED, Mode.AVOID_TURN_R, 1.2, stall_reason="blocked")
    memory = PusherMemory(formation=stall)
    outs = []
    for tick in range(NOW, NOW + ticks):
        fresh = tick - 1 if tick != halt_at else OLD
        held = HeldPerceptions(fresh, 0)
        box = mk_box(-math.radians(24.0), math.radians(12.0), 1.0, [0.0] * 5, True)
        inputs = PusherInputs(
            tick=tick, own=LEFT, box=box, own_previous=LEFT, partner=TimedPose(tick - 1, RIGHT),
            partner_gone=False, joined_tick=0, perceptions={fresh: view(DEST)},
            own_held=held, partner_held=held,
        )  # fmt: skip
        out = pusher_tick(config, inputs, memory)
        memory = out.memory
        outs.append(out)
    return outs


def test_a_watchdog_stall_that_stood_final_stop_s_is_announced_for_good_once() -> None:
    """The simulator ends the run on it (sim_stops.py); before, a stall idled to the time
    limit. A fail-safe STOP between (it resumes into STALLED) does not start the count afresh."""
    from agents.strategy.pusher_tick import STALLED_FOR_GOOD_EVENT

    n = final_stop_ticks(10)
    for halt_at in (None, NOW + 3):
        outs = _stalled_run(2 * n, halt_at)
        assert all(o.wheels == STOPPED for o in outs)
        said = [(i, e.detail) for i, o in enumerate(outs) for e in o.events
                if e.kind == STALLED_FOR_GOOD_EVENT]  # fmt: skip
        assert said == [(n - 1, "blocked")]


def test_no_watcher_a_hold_for_unscanned_ground_is_a_stop_that_says_where() -> None:
    """With no watcher left, WAIT_SCAN (holding for ground nobody scanned) would wait for a
    scout that cannot come; the verdict turns it into a stop naming the spot."""
    from agents.strategy.formation import FormationState
    from agents.strategy.pusher_tick import _unscannable

    go = DegradedVerdict(True, "no watcher: last map, 1.00 m ahead clear and mapped")
    holding = FormationState(
        Mode.WAIT_SCAN, Mode.TRACK_FORWARD, 0.7, unscanned=Point(x_m=2.0, y_m=9.5)
    )
    stop = _unscannable(go, holding)
    assert not stop.go and stop.reason.startswith("no watcher, no spare: the way at (2.0, 9.5) m")
    assert "not mapped" in stop.reason
    moving = FormationState(Mode.TRACK_FORWARD, Mode.TRACK_FORWARD, 0.7)
    assert _unscannable(go, moving) is go
