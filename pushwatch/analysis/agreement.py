"""Do the two pushers agree? Their modes tick by tick, from the AgentState messages they publish.

Both pushers run the same formation decision on what should be the same inputs, so the mode
each announces in its state of tick k (the mode it is in when it starts k) should be the
other's too. This measures how far that holds in a recording: the longest run of consecutive
ticks with different modes, how many ticks differ, and how many ticks apart the two first
left STOP (started pushing).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from bus_schemas import codec
from bus_schemas import messages as m
from pushwatch.analysis.timeline import recording_pushers
from pushwatch.recording.mcap_reader import iter_messages, read_metadata
from pushwatch.recording.topics import read_run_topics

STOP_MODE = "stop"


@dataclass(frozen=True, slots=True)
class Agreement:
    ticks_compared: int  # ticks with a state of both pushers
    ticks_apart: int  # of those, ticks whose modes differ
    longest_apart_ticks: int  # the longest run of consecutive such ticks
    first_apart_tick: int | None  # the first tick whose modes differ
    start_gap_ticks: int | None  # |first tick out of STOP, left - right|; None if one never left


def pusher_states(path: str | Path, run_id: str) -> dict[str, dict[int, m.AgentState]]:
    """Each of the formation's pushers' states in a recording of run ``run_id``, by tick (a
    re-sent duplicate counts once), left first (timeline.recording_pushers). Files of either
    topic form (``/agent/pusher_l/state``, or older files'
    ``pushwatch/<run-id>/agent/pusher_l/state``)."""
    pushers = recording_pushers(read_metadata(path))
    states = {f"agent/{robot}/state": robot for robot in pushers}
    keys = read_run_topics(path, run_id).keys
    topics = {topic: states[rel] for topic, rel in keys.items() if rel in states}
    found: dict[str, dict[int, m.AgentState]] = {robot: {} for robot in states.values()}
    for msg in iter_messages(path, keys=list(topics)):
        robot = topics.get(msg.topic)
        if robot is not None:
            state = codec.decode(m.AgentState, msg.payload)
            found[robot][state.header.tick] = state
    return found


def agreement(left: Iterable[m.AgentState], right: Iterable[m.AgentState]) -> Agreement:
    """How far the two pushers' modes agree, tick by tick."""
    by_left = {s.header.tick: s.mode for s in left}
    by_right = {s.header.tick: s.mode for s in right}
    common = sorted(by_left.keys() & by_right.keys())
    apart = longest = run = 0
    first: int | None = None
    previous: int | None = None
    for tick in common:
        if by_left[tick] == by_right[tick]:
            run = 0
        else:
            apart += 1
            # A tick missing from one side breaks the run: only consecutive ticks count.
            run = run + 1 if previous == tick - 1 and run > 0 else 1
            longest = max(longest, run)
            first = tick if first is None else first
        previous = tick
    starts = [_first_move(modes) for modes in (by_left, by_right)]
    gap = None if None in starts else abs(starts[0] - starts[1])  # type: ignore[operator]
    return Agreement(len(common), apart, longest, first, gap)


def _first_move(modes: dict[int, str]) -> int | None:
    return next((tick for tick in sorted(modes) if modes[tick] != STOP_MODE), None)


def recorded_agreement(path: str | Path, run_id: str) -> Agreement:
    left, right = pusher_states(path, run_id).values()
    return agreement(left.values(), right.values())


__all__ = ["Agreement", "agreement", "pusher_states", "recorded_agreement"]
