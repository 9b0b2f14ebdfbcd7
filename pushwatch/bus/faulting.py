"""Fault injection inside the bus runtime: every subscribed message passes the receiver's
:class:`~pushwatch.faults.inbox.FaultInbox` before it reaches its handler.

Decisions are made on the receiving side from the message's own header (sender, seq, tick), so a
lockstep run with the same seed and plan is repeatable bit for bit. A message that is dropped or
held is *withheld*: a lockstep receiver treats its (key, tick) as settled instead of waiting for
it. Every injected fault is published as an Event on ``faults/<receiver>``, stamped with the
message's own tick and stamp.

In lockstep the events leave in an order of their own, not in arrival order: messages of one
tick from several senders (three agents' commands, a frozen receiver's backlog) arrive in an
order that depends on timing, and each event takes the next ``seq`` of ``faults/<receiver>``.
So they wait until their tick is settled for the receiver (``SETTLED_LAG_TICKS`` behind the
tick it starts) and leave sorted by the message they are about: same run, same payloads. An
event about a message that arrives after its tick was published leaves when the receiver is
done, sorted with the rest: when it arrives depends on timing. So does every event about a
message stamped in a freeze of its sender (or of this receiver), wherever it arrives: the
frozen process sends those whenever it happens to run — ahead of the freeze (it settles
those ticks as silent as soon as it is done with the tick before, if the signal has not come
yet), partly before the signal and partly after, or all after it resumes — so whether it
arrives before or after its tick is published is timing, and the lag cannot sort it.
When the receiver is done, only the events about messages a tick it began could use are
published: whether a message meant for a tick after the run's last (the watcher's last
perception) arrives before the run's end or after it is timing too.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from bus_schemas.keys import sender_of
from bus_schemas.messages import Header
from pushwatch.faults.engine import relative_key
from pushwatch.faults.inbox import FaultInbox, peek_header

Handler = Callable[[str, bytes], None]
Emit = Callable[[str, int, int, str], None]  # kind, tick, stamp_ns, detail

WITHHELD_MEMORY_TICKS = 200  # a lockstep receiver asks about recent ticks only
# When a lockstep receiver starts tick k, every message of tick k-2 and before has arrived or
# been settled: a pusher starts k once its own inputs of k are in and decides k-1 only after
# the partner's state and the perception of k-2; the simulator starts k after every command of
# k-1. (The perception and partner state of k-1 may still be on their way at the start of k.)
SETTLED_LAG_TICKS = 2

# (message tick, relative key, sender, seq, index in its decision) -> the event to publish
_PendingKey = tuple[int, str, str, int, int]


class FaultFilter:
    def __init__(
        self,
        inbox: FaultInbox[tuple[Handler, bytes]],
        emit: Emit,
        loop: asyncio.AbstractEventLoop,
        prefix: str,
    ) -> None:
        self._inbox = inbox
        self._emit = emit
        self._sorted = inbox.clock == "lockstep"  # realtime: no run repeats, events leave now
        self._pending: dict[_PendingKey, tuple[str, int, int, str]] = {}
        self._late: dict[_PendingKey, tuple[str, int, int, str]] = {}  # published at the end
        self._published_through = -1  # the newest tick whose events have been published
        self._begun = -1  # the newest tick this receiver began
        self._loop = loop
        self._prefix = prefix
        self._withheld: set[tuple[str, int]] = set()
        self._listeners: list[Callable[[], None]] = []

    def on_withheld(self, listener: Callable[[], None]) -> None:
        """``listener()`` after a message is withheld: whoever waits for it can now go on."""
        self._listeners.append(listener)

    def deliver(self, handler: Handler, key: str, payload: bytes) -> None:
        header = peek_header(payload)
        if header is None:  # not one of ours: the handler's validation rejects it
            handler(key, payload)
            return
        receipt = self._inbox.receive(key, (handler, payload), header)
        rel = relative_key(key, self._prefix)
        for index, fault in enumerate(receipt.decision.faults):
            detail = f"{fault.rule}: {rel} from {header.sender} seq {header.seq}: {fault.detail}"
            event = (fault.event_kind, header.tick, header.stamp_ns, detail)
            if self._sorted:
                late = header.tick <= self._published_through or self._silent(header)
                waiting = self._late if late else self._pending
                waiting[(header.tick, rel, header.sender, header.seq, index)] = event
            else:
                self._emit(*event)
        for d in receipt.now:
            d.payload[0](d.key, d.payload[1])
        if receipt.withheld:
            self._withheld.add((key, receipt.tick))
            for listener in self._listeners:
                listener()
        for delay_s, d in receipt.later:
            self._loop.call_later(delay_s, d.payload[0], d.key, d.payload[1])

    def advance(
        self, tick: int, *, catching_up: bool = False, clock_tick: int | None = None
    ) -> None:
        """The receiver starts ``tick``: hand on what was held until now, and publish the fault
        events of the ticks now settled. A receiver ``catching_up`` (it has seen a newer clock:
        a frozen one working off its backlog) has not yet heard everything of older ticks; its
        events wait until it has caught up."""
        # An agent starts looking at tick k+1 as soon as it is done with k (a fault may settle
        # it without its clock): it has begun k+1 only once the clock of k+1 is there.
        self._begun = max(self._begun, tick if clock_tick is None else min(tick, clock_tick))
        if not catching_up:
            self._publish_settled(tick - SETTLED_LAG_TICKS)
        for d in self._inbox.advance(tick):
            d.payload[0](d.key, d.payload[1])
        floor = tick - WITHHELD_MEMORY_TICKS
        if any(t < floor for _, t in self._withheld):
            self._withheld = {(k, t) for k, t in self._withheld if t >= floor}

    def flush(self) -> None:
        """The receiver is done: publish the events still waiting about messages that a tick it
        began could use (see the module's docstring); forget the others."""
        self._pending.update(self._late)
        self._late.clear()
        used = self._inbox.consumed_at
        self._pending = {
            k: event for k, event in self._pending.items() if used(k[1], k[0]) <= self._begun
        }
        self._publish_settled(None)

    def _publish_settled(self, up_to_tick: int | None) -> None:
        if up_to_tick is not None:
            self._published_through = max(self._published_through, up_to_tick)
        if not self._pending:
            return
        ready = sorted(k for k in self._pending if up_to_tick is None or k[0] <= up_to_tick)
        for k in ready:
            self._emit(*self._pending.pop(k))

    def _silent(self, header: Header) -> bool:
        """Whether the message is of a tick its sender is frozen at for this receiver (or this
        receiver is frozen at): when such a message comes is no function of ticks at all."""
        engine = self._inbox.engine
        return engine.can_silence and engine.silent(header.sender, header.tick)

    def withheld(self, key: str, tick: int) -> bool:
        """True when the message of (key, tick) will not be handed on: dropped or held, or its
        sender (or this receiver) is frozen then, so that it is never even sent or heard."""
        if (key, tick) in self._withheld:
            return True
        engine = self._inbox.engine
        if not engine.can_silence:  # agents ask this several times a tick: no key parsing then
            return False
        sender = sender_of(relative_key(key, self._prefix))
        return sender is not None and engine.silent(sender, tick)
