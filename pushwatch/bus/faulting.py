"""Fault injection inside the bus runtime: every subscribed message passes the receiver's
:class:`~pushwatch.faults.inbox.FaultInbox` before it reaches its handler.

Decisions are made on the receiving side from the message's own header (sender, seq, tick), so a
lockstep run with the same seed and plan is repeatable bit for bit. A message that is dropped or
held is *withheld*: a lockstep receiver treats its (key, tick) as settled instead of waiting for
it. Every injected fault is published as an Event on ``faults/<receiver>``, stamped with the
message's own tick and stamp.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from bus_schemas.keys import sender_of
from pushwatch.faults.engine import relative_key
from pushwatch.faults.inbox import FaultInbox, peek_header

Handler = Callable[[str, bytes], None]
Emit = Callable[[str, int, int, str], None]  # kind, tick, stamp_ns, detail

WITHHELD_MEMORY_TICKS = 200  # a lockstep receiver asks about recent ticks only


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
        for fault in receipt.decision.faults:
            detail = f"{fault.rule}: {rel} from {header.sender} seq {header.seq}: {fault.detail}"
            self._emit(fault.event_kind, header.tick, header.stamp_ns, detail)
        for d in receipt.now:
            d.payload[0](d.key, d.payload[1])
        if receipt.withheld:
            self._withheld.add((key, receipt.tick))
            for listener in self._listeners:
                listener()
        for delay_s, d in receipt.later:
            self._loop.call_later(delay_s, d.payload[0], d.key, d.payload[1])

    def advance(self, tick: int) -> None:
        """The receiver starts ``tick``: hand on what was held until now."""
        for d in self._inbox.advance(tick):
            d.payload[0](d.key, d.payload[1])
        floor = tick - WITHHELD_MEMORY_TICKS
        if any(t < floor for _, t in self._withheld):
            self._withheld = {(k, t) for k, t in self._withheld if t >= floor}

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
