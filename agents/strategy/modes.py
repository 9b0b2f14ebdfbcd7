"""The mode tables: the one place where mode transitions are decided.

Each step of the formation (and of the watcher) first reduces its inputs to exactly one
:class:`Event` (by geometry, in formation.py / watcher.py), then looks up (mode, event) here.
A pair that is not listed keeps the current mode: events that mean nothing in a mode (say
TURN_END while tracking) are ignored rather than guessed at. ``PREVIOUS`` means "the mode that
was active before STOP" (or WAIT_SCAN), which is how a fail-safe stop resumes an avoidance
where it left off.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Final


class Mode(StrEnum):
    """Formation modes; the value is what AgentState.mode carries."""

    TRACK_FORWARD = "track_forward"  # Eq. (15) Forward
    TRACK_TURN_L = "track_turn_l"  # Eq. (15) TurnL (or destination behind: keep turning)
    TRACK_TURN_R = "track_turn_r"  # Eq. (15) TurnR
    AVOID_APPROACH = "avoid_approach"  # obstacle stored (Eq. (10)), forward until the turn is due
    AVOID_TURN_L = "avoid_turn_l"  # obstacle avoidance turn, Eq. (11) chose left
    AVOID_TURN_R = "avoid_turn_r"  # ... chose right
    AVOID_PASS = "avoid_pass"  # forward after Eq. (14) until the obstacle is behind
    STOP = "stop"  # fail safe: stale perception, lost partner, no destination yet
    DONE = "done"  # the box is at the destination
    STALLED = "stalled"  # the progress watchdog gave up: stopped for good, the state says why
    WAIT_SCAN = "wait_scan"  # held: ground in the corridor ahead nobody scanned (issue 12)


class Event(StrEnum):
    HALT = "halt"  # inputs unusable: stale/missing perception, lost partner, no destination
    RESUME = "resume"  # inputs usable again (only meaningful in STOP)
    ARRIVED = "arrived"  # box estimate within the done distance of the destination
    DEPARTED = "departed"  # ... no longer (a moving destination drove off)
    OBSTACLE_AHEAD = "obstacle_ahead"  # Eq. (10) η ≤ 0 for a new cluster; the turn can wait
    START_TURN_L = "start_turn_l"  # the avoidance turn is due now, left (Eq. (11))
    START_TURN_R = "start_turn_r"  # ... right
    TURN_END = "turn_end"  # Eq. (14): the obstacle is abeam and out of the corridor
    PASSED = "passed"  # the whole cluster is behind the pusher line by the pass margin
    REPLAN_L = "replan_l"  # the watchdog: the avoidance turn made no progress, turn left instead
    REPLAN_R = "replan_r"  # ... right instead
    NO_PROGRESS = "no_progress"  # the watchdog: no progress and nothing left to re-plan
    DEST_AHEAD = "dest_ahead"  # Eq. (15) Forward
    DEST_LEFT = "dest_left"  # Eq. (15) TurnL
    DEST_RIGHT = "dest_right"  # Eq. (15) TurnR
    UNSCANNED = "unscanned"  # ground nobody scanned in the corridor ahead: hold (formation.py)
    SCANNED = "scanned"  # ... all of it scanned now: go on where the hold began
    NONE = "none"  # nothing new


class _Previous:
    """Marker: return to the mode that was active before STOP."""

    def __repr__(self) -> str:
        return "PREVIOUS"


PREVIOUS: Final = _Previous()

_TRACKING = (Mode.TRACK_FORWARD, Mode.TRACK_TURN_L, Mode.TRACK_TURN_R)
_MOVING = (*_TRACKING, Mode.AVOID_APPROACH, Mode.AVOID_TURN_L, Mode.AVOID_TURN_R, Mode.AVOID_PASS)

TRANSITIONS: Final[dict[tuple[Mode, Event], Mode | _Previous]] = {
    # Fail safe from anywhere (STOP itself included: it stays STOP).
    # STALLED too: STOP then resumes into STALLED (PREVIOUS), so a stall is never undone.
    **{
        (m, Event.HALT): Mode.STOP
        for m in (*_MOVING, Mode.STOP, Mode.DONE, Mode.STALLED, Mode.WAIT_SCAN)
    },
    (Mode.STOP, Event.RESUME): PREVIOUS,
    # Unscanned ground ahead (issue 12): hold until the watcher has scanned it, then go on in
    # the mode the hold began in (PREVIOUS, as after STOP); held too long, stop for good.
    **{(m, Event.UNSCANNED): Mode.WAIT_SCAN for m in _MOVING},
    (Mode.WAIT_SCAN, Event.SCANNED): PREVIOUS,
    (Mode.WAIT_SCAN, Event.NO_PROGRESS): Mode.STALLED,
    # Arrival wins over everything else that moves.
    **{(m, Event.ARRIVED): Mode.DONE for m in _MOVING},
    (Mode.DONE, Event.DEPARTED): Mode.TRACK_FORWARD,
    # Destination tracking, Eq. (15).
    **{(m, Event.DEST_AHEAD): Mode.TRACK_FORWARD for m in _TRACKING},
    **{(m, Event.DEST_LEFT): Mode.TRACK_TURN_L for m in _TRACKING},
    **{(m, Event.DEST_RIGHT): Mode.TRACK_TURN_R for m in _TRACKING},
    # Obstacle detected (Eq. (10)) while tracking or passing a previous obstacle.
    **{(m, Event.OBSTACLE_AHEAD): Mode.AVOID_APPROACH for m in (*_TRACKING, Mode.AVOID_PASS)},
    **{
        (m, Event.START_TURN_L): Mode.AVOID_TURN_L
        for m in (*_TRACKING, Mode.AVOID_APPROACH, Mode.AVOID_PASS)
    },
    **{
        (m, Event.START_TURN_R): Mode.AVOID_TURN_R
        for m in (*_TRACKING, Mode.AVOID_APPROACH, Mode.AVOID_PASS)
    },
    # Eq. (14), then the forward pass, then back to Eq. (15).
    (Mode.AVOID_TURN_L, Event.TURN_END): Mode.AVOID_PASS,
    (Mode.AVOID_TURN_R, Event.TURN_END): Mode.AVOID_PASS,
    (Mode.AVOID_PASS, Event.PASSED): Mode.TRACK_FORWARD,
    # The progress watchdog (formation.py, "No mode without progress"): an avoidance turn
    # that stalls or over-turns is tried the other way once; anything else that makes no
    # progress stops for good.
    (Mode.AVOID_TURN_L, Event.REPLAN_R): Mode.AVOID_TURN_R,
    (Mode.AVOID_TURN_R, Event.REPLAN_L): Mode.AVOID_TURN_L,
    **{(m, Event.NO_PROGRESS): Mode.STALLED for m in _MOVING},
}


def next_mode(mode: Mode, event: Event, previous: Mode) -> Mode:
    """The table lookup; unlisted pairs keep ``mode``; PREVIOUS resolves to ``previous``."""
    target = TRANSITIONS.get((mode, event), mode)
    if isinstance(target, _Previous):
        return previous
    return target


# ---------------------------------------------------------------------- the watcher


class WatcherMode(StrEnum):
    SEARCH = "search"  # no destination seen yet: forward (with Eq. (12)) to get a line of sight
    FORWARD = "forward"  # Eq. (8)
    TURN_L = "turn_l"  # Eq. (6) heading adjustment, left wheel at 0
    TURN_R = "turn_r"  # ... right wheel at 0
    AVOID_TURN_L = "avoid_turn_l"  # Eq. (12) TurnL: an obstacle point in its own path
    AVOID_TURN_R = "avoid_turn_r"  # Eq. (12) TurnR
    AVOID_FORWARD = "avoid_forward"  # Eq. (12) Forward past an obstacle that blocks the way
    ARRIVED = "arrived"  # Eq. (9), within the standoff of the destination


class WatcherEvent(StrEnum):
    NO_DESTINATION = "no_destination"
    AT_DESTINATION = "at_destination"
    DEST_AHEAD = "dest_ahead"
    DEST_LEFT = "dest_left"
    DEST_RIGHT = "dest_right"
    BLOCKED_TURN_L = "blocked_turn_l"
    BLOCKED_TURN_R = "blocked_turn_r"
    DETOUR = "detour"  # the way to the destination is blocked but straight ahead is free


# The watcher is reactive: every event leads to the same mode whatever the current one (the
# hysteresis lives in how the events are computed), so its table is one column.
WATCHER_TRANSITIONS: Final[dict[WatcherEvent, WatcherMode]] = {
    WatcherEvent.NO_DESTINATION: WatcherMode.SEARCH,
    WatcherEvent.AT_DESTINATION: WatcherMode.ARRIVED,
    WatcherEvent.DEST_AHEAD: WatcherMode.FORWARD,
    WatcherEvent.DEST_LEFT: WatcherMode.TURN_L,
    WatcherEvent.DEST_RIGHT: WatcherMode.TURN_R,
    WatcherEvent.BLOCKED_TURN_L: WatcherMode.AVOID_TURN_L,
    WatcherEvent.BLOCKED_TURN_R: WatcherMode.AVOID_TURN_R,
    WatcherEvent.DETOUR: WatcherMode.AVOID_FORWARD,
}
