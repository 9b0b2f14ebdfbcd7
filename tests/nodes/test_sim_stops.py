"""The simulator's ear for a degraded team's stop for good (pushwatch/nodes/sim_stops.py): each
robot's newest announcement by tick, whatever order they arrived in, other events ignored."""

from __future__ import annotations

from collections.abc import Callable

from agents.strategy.degraded import StopSaid
from agents.strategy.pusher_tick import DEGRADED_GO_EVENT, STOPPED_FOR_GOOD_EVENT
from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from pushwatch.nodes.sim_stops import StopBook

KEYS = RunKeys("r1")


def _event(robot: str, tick: int, kind: str, detail: str = "why") -> bytes:
    header = m.Header(sender=robot, seq=tick, tick=tick, stamp_ns=tick * 100_000_000)
    return codec.encode(m.Event(header=header, kind=kind, source=robot, detail=detail))


def _wired() -> tuple[StopBook, dict[str, Callable[[str, bytes], None]]]:
    handlers: dict[str, Callable[[str, bytes], None]] = {}
    book = StopBook()
    book.wire(handlers.__setitem__, KEYS, ("pusher_l", "pusher_r"))
    return book, handlers


def test_the_newest_announcement_by_tick_stands_whatever_order_they_came_in() -> None:
    book, handlers = _wired()
    on_event = handlers[KEYS.events("pusher_l")]
    on_event("", _event("pusher_l", 345, DEGRADED_GO_EVENT, "go on"))
    on_event("", _event("pusher_l", 340, STOPPED_FOR_GOOD_EVENT))
    on_event("", _event("pusher_l", 341, "box_lost"))  # not an announcement
    assert book.said_up_to(339) == {}
    assert book.said_up_to(344) == {"pusher_l": StopSaid(340, True, "why")}
    assert book.said_up_to(345) == {"pusher_l": StopSaid(345, False, "go on")}


def test_it_listens_on_each_robots_events_and_counts_what_it_cannot_read() -> None:
    book, handlers = _wired()
    assert list(handlers) == [KEYS.events("pusher_l"), KEYS.events("pusher_r")]
    handlers[KEYS.events("pusher_r")]("", b"not a message")
    assert book.rejected == 1 and book.said_up_to(1000) == {}


def test_a_watchdog_stall_for_good_is_heard_as_final_and_stalled() -> None:
    from agents.strategy.pusher_tick import STALLED_FOR_GOOD_EVENT

    book, handlers = _wired()
    handlers[KEYS.events("pusher_r")]("", _event("pusher_r", 137, STALLED_FOR_GOOD_EVENT, "bl"))
    assert book.said_up_to(137) == {"pusher_r": StopSaid(137, True, "bl", stalled=True)}
