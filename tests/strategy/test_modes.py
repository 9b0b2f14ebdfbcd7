"""The mode tables: what every (mode, event) pair leads to."""

from __future__ import annotations

import pytest

from agents.strategy.modes import (
    PREVIOUS,
    TRANSITIONS,
    WATCHER_TRANSITIONS,
    Event,
    Mode,
    WatcherEvent,
    WatcherMode,
    next_mode,
)

MOVING = [
    Mode.TRACK_FORWARD,
    Mode.TRACK_TURN_L,
    Mode.TRACK_TURN_R,
    Mode.AVOID_APPROACH,
    Mode.AVOID_TURN_L,
    Mode.AVOID_TURN_R,
    Mode.AVOID_PASS,
]
TRACKING = MOVING[:3]

EXPECTED: dict[tuple[Mode, Event], Mode | object] = {
    **{(m, Event.HALT): Mode.STOP for m in Mode},
    (Mode.STOP, Event.RESUME): PREVIOUS,
    **{(m, Event.ARRIVED): Mode.DONE for m in MOVING},
    (Mode.DONE, Event.DEPARTED): Mode.TRACK_FORWARD,
    **{(m, Event.DEST_AHEAD): Mode.TRACK_FORWARD for m in TRACKING},
    **{(m, Event.DEST_LEFT): Mode.TRACK_TURN_L for m in TRACKING},
    **{(m, Event.DEST_RIGHT): Mode.TRACK_TURN_R for m in TRACKING},
    **{(m, Event.OBSTACLE_AHEAD): Mode.AVOID_APPROACH for m in [*TRACKING, Mode.AVOID_PASS]},
    **{
        (m, Event.START_TURN_L): Mode.AVOID_TURN_L
        for m in [*TRACKING, Mode.AVOID_APPROACH, Mode.AVOID_PASS]
    },
    **{
        (m, Event.START_TURN_R): Mode.AVOID_TURN_R
        for m in [*TRACKING, Mode.AVOID_APPROACH, Mode.AVOID_PASS]
    },
    (Mode.AVOID_TURN_L, Event.TURN_END): Mode.AVOID_PASS,
    (Mode.AVOID_TURN_R, Event.TURN_END): Mode.AVOID_PASS,
    (Mode.AVOID_PASS, Event.PASSED): Mode.TRACK_FORWARD,
    (Mode.AVOID_TURN_L, Event.REPLAN_R): Mode.AVOID_TURN_R,
    (Mode.AVOID_TURN_R, Event.REPLAN_L): Mode.AVOID_TURN_L,
    **{(m, Event.NO_PROGRESS): Mode.STALLED for m in MOVING},
    # Issue 12: hold for ground nobody scanned, resume where the hold began, bounded.
    **{(m, Event.UNSCANNED): Mode.WAIT_SCAN for m in MOVING},
    (Mode.WAIT_SCAN, Event.SCANNED): PREVIOUS,
    (Mode.WAIT_SCAN, Event.NO_PROGRESS): Mode.STALLED,
}


def test_the_table_is_exactly_the_documented_one() -> None:
    assert TRANSITIONS == EXPECTED


@pytest.mark.parametrize("mode", list(Mode))
@pytest.mark.parametrize("event", list(Event))
def test_every_pair(mode: Mode, event: Event) -> None:
    """Listed pairs go where the table says; every other pair keeps the mode (an event that
    means nothing in a mode is ignored, never guessed at); PREVIOUS resumes."""
    result = next_mode(mode, event, previous=Mode.AVOID_PASS)
    target = EXPECTED.get((mode, event), mode)
    assert result is (Mode.AVOID_PASS if target is PREVIOUS else target)


def test_modes_stringify_for_agent_state() -> None:
    assert str(Mode.TRACK_FORWARD) == "track_forward"
    assert {str(m) for m in Mode} == {
        "track_forward",
        "track_turn_l",
        "track_turn_r",
        "avoid_approach",
        "avoid_turn_l",
        "avoid_turn_r",
        "avoid_pass",
        "stop",
        "done",
        "stalled",
        "wait_scan",
    }
    assert all(len(str(m)) <= 32 for m in (*Mode, *WatcherMode))  # AgentState.mode limit


def test_watcher_table_covers_every_event() -> None:
    assert set(WATCHER_TRANSITIONS) == set(WatcherEvent)
    assert WATCHER_TRANSITIONS[WatcherEvent.DETOUR] is WatcherMode.AVOID_FORWARD
    assert WATCHER_TRANSITIONS[WatcherEvent.BLOCKED_TURN_R] is WatcherMode.AVOID_TURN_R
