"""A receiving process's fault shim: engine decisions turned into what to hand on, and when.

Wire one :class:`FaultInbox` per process between the bus and the message handlers:

* every arriving message goes through :meth:`FaultInbox.receive`; hand ``receipt.now`` to the
  handlers in that order, publish each of ``receipt.decision.faults`` as an Event, schedule
  ``receipt.later`` (realtime only) with ``loop.call_later``;
* ``receipt.withheld`` means this message is not delivered now (dropped, held or reordered):
  a lockstep receiver must count its (key, tick) as settled instead of waiting for it;
* call :meth:`FaultInbox.advance` with each new receiver tick *before* stepping that tick and
  hand the returned deliveries on first: that is where held messages come back.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Generic, Literal, TypeVar

import msgspec

from bus_schemas.keys import matches
from bus_schemas.messages import Header
from pushwatch.faults.engine import DELIVER, Action, Decision, FaultEngine, relative_key
from pushwatch.faults.queue import Held, InboundQueue

P = TypeVar("P")
Clock = Literal["lockstep", "realtime"]

# The pushers use the perception and the partner's state of tick k-1 at their step k
# (pushwatch/nodes/pusher.py). Holding such a message until tick t+d would make it only d-1 ticks
# staler than without the fault; releasing it at t+d+1 makes every delay exactly d ticks.
PUSHER_CONSUME_LAG: Mapping[str, int] = {"agent/*/perception": 1, "agent/*/state": 1}


@dataclass(frozen=True, slots=True)
class Delivery(Generic[P]):
    """A message to hand to its handler (``key`` as it came from the bus)."""

    key: str
    payload: P
    sender: str
    seq: int
    tick: int


@dataclass(frozen=True, slots=True)
class Receipt(Generic[P]):
    decision: Decision
    key: str  # the arriving message's key and tick: what a lockstep receiver settles
    tick: int
    now: tuple[Delivery[P], ...] = ()  # hand on now, in this order
    later: tuple[tuple[float, Delivery[P]], ...] = ()  # realtime holds: (delay_s, delivery)
    withheld: bool = False  # this message is not among ``now``


class _HeaderOnly(msgspec.Struct):
    header: Header  # every other field is skipped, not decoded


_HEADER_DECODER = msgspec.json.Decoder(_HeaderOnly)


def peek_header(payload: bytes) -> Header | None:
    """The header of a wire message without decoding the rest; None if it has none."""
    try:
        return _HEADER_DECODER.decode(payload).header
    except msgspec.DecodeError:
        return None


class FaultInbox(Generic[P]):
    """Holds, reorders and duplicates for one receiver; ``P`` is whatever the caller keeps."""

    def __init__(
        self,
        engine: FaultEngine,
        *,
        prefix: str = "",
        clock: Clock = "lockstep",
        consume_lag: Mapping[str, int] | None = None,
    ) -> None:
        self.engine = engine
        self.clock = clock
        self._prefix = prefix
        self._lags = tuple((consume_lag or {}).items())
        self._lag_of: dict[str, int] = {}
        self._queue: InboundQueue[Delivery[P]] = InboundQueue()
        self._reordered: dict[tuple[str, str], list[Held[Delivery[P]]]] = {}
        self.receiver_tick = -1

    @property
    def receiver(self) -> str:
        return self.engine.receiver

    def pending(self) -> int:
        """How many deliveries are still held (delayed or reordered)."""
        return len(self._queue) + sum(len(v) for v in self._reordered.values())

    def receive(self, key: str, payload: P, header: Header) -> Receipt[P]:
        h = header
        return self.receive_fields(
            key, payload, sender=h.sender, seq=h.seq, tick=h.tick, stamp_ns=h.stamp_ns
        )

    def receive_fields(
        self, key: str, payload: P, *, sender: str, seq: int, tick: int, stamp_ns: int
    ) -> Receipt[P]:
        rel = relative_key(key, self._prefix) if self._prefix else key
        decision = DELIVER
        if self.engine.active:
            decision = self.engine.on_message(rel, sender, seq, tick, stamp_ns / 1e9)
        this = Delivery(key, payload, sender, seq, tick)
        # The arrival of the next message of a key is what releases one held for reordering.
        after = self._take_reordered(key, sender)
        if decision.action is Action.DROP:
            return Receipt(decision, key, tick, now=after, withheld=True)
        copies = (this,) * decision.copies
        if decision.action is Action.HOLD:
            held = self._hold(decision, rel, copies)
            if held is not None:
                return Receipt(decision, key, tick, now=after, later=held, withheld=True)
        elif decision.reorder:
            due = tick + decision.reorder_max_ticks
            self._reordered[(key, sender)] = [_held(due, d) for d in copies]
            return Receipt(decision, key, tick, now=after, withheld=True)
        return Receipt(decision, key, tick, now=copies + after)

    def _hold(
        self, decision: Decision, rel: str, copies: tuple[Delivery[P], ...]
    ) -> tuple[tuple[float, Delivery[P]], ...] | None:
        """Holds the copies; None if they are already due (deliver them now)."""
        if self.clock == "realtime":
            return tuple((decision.delay_s, d) for d in copies)
        if decision.release_tick is None:
            return None  # a delay in ms only, rounded to no tick at all
        due = decision.release_tick + self._lag(rel)
        if due <= self.receiver_tick:
            return None  # arrived after it was due: as if released by advance() already
        for d in copies:
            self._queue.hold(_held(due, d))
        return ()

    def consumed_at(self, rel: str, tick: int) -> int:
        """The receiver's tick that uses the message of (``rel``, ``tick``): a pusher decides
        tick k from the perception and partner state of k-1 (``consume_lag``)."""
        return tick + self._lag(rel)

    def _lag(self, rel: str) -> int:
        found = self._lag_of.get(rel)
        if found is None:
            found = next((lag for expr, lag in self._lags if matches(expr, rel)), 0)
            self._lag_of[rel] = found
        return found

    def _take_reordered(self, key: str, sender: str) -> tuple[Delivery[P], ...]:
        held = self._reordered.pop((key, sender), None)
        return tuple(h.payload for h in held) if held else ()

    def advance(self, receiver_tick: int) -> list[Delivery[P]]:
        """The receiver is at ``receiver_tick``: every held delivery now due, in release order."""
        self.receiver_tick = max(self.receiver_tick, receiver_tick)
        due = self._queue.released(self.receiver_tick)
        for link, held in list(self._reordered.items()):
            if held[0].due_tick <= self.receiver_tick:
                due.extend(self._reordered.pop(link))
        due.sort(key=lambda h: h.order)
        return [h.payload for h in due]


def _held(due_tick: int, d: Delivery[P]) -> Held[Delivery[P]]:
    return Held(due_tick, d.key, d.sender, d.seq, d.tick, d)


def receive_bytes(inbox: FaultInbox[bytes], key: str, payload: bytes) -> Receipt[bytes]:
    """For callers that hold raw wire bytes: a message without a header passes untouched."""
    header = peek_header(payload)
    if header is None:
        return Receipt(DELIVER, key, -1, now=(Delivery(key, payload, "", -1, -1),))
    return inbox.receive(key, payload, header)
