"""Publishing a process's messages: one gap-free sequence per key, optional bursts."""

from __future__ import annotations

import weakref
from collections.abc import Iterator
from contextlib import contextmanager

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from pushwatch.bus.zenoh_bus import Bus

# Every Outbox of one bus numbers a (sender, key) from one Sequencer: the simulator puts its
# process-fault steps and pushes on faults/sim through its own Outbox, and its fault layer puts
# what it withheld there through another (pushwatch/bus/process.py); with a counter each, the
# key carried two runs of seq 0, 1, 2, ... and `pushwatch info` showed gaps that were not there.
_SEQUENCES: weakref.WeakKeyDictionary[Bus, dict[tuple[str, str], Sequencer]] = (
    weakref.WeakKeyDictionary()
)


class Outbox:
    """Headers and puts for one sender; every key's ``seq`` runs 0, 1, 2, ... without gaps,
    whichever of the bus's Outboxes of that sender puts on it.

    It keeps the last payload it put on each key, so that a message lost with a cut link can
    be sent again as it was (:meth:`resend`): the same bytes, the same ``seq``; a receiver that
    had it already sees a duplicate, which every tick buffer absorbs.
    """

    def __init__(self, bus: Bus, sender: str) -> None:
        self._bus = bus
        self._sender = sender
        self._seq = _SEQUENCES.setdefault(bus, {})
        self._burst: list[tuple[str, bytes]] | None = None
        self._last: dict[str, bytes] = {}

    def header(self, key: str, tick: int, stamp_ns: int) -> m.Header:
        seq = self._seq.get((self._sender, key))
        if seq is None:
            seq = self._seq[(self._sender, key)] = Sequencer(self._sender)
        return seq.header(tick, stamp_ns)

    def event(self, key: str, tick: int, stamp_ns: int, kind: str, detail: str) -> None:
        """An Event from this sender (the details are bounded: a message has a size limit)."""
        header = self.header(key, tick, stamp_ns)
        self.put(key, m.Event(header=header, kind=kind, source=self._sender, detail=detail[:4000]))

    def put(self, key: str, msg: m.Struct) -> None:
        payload = codec.encode(msg)
        self._last[key] = payload
        if self._burst is None:
            self._bus.put(key, payload)
        else:
            self._burst.append((key, payload))

    def resend(self, keys: tuple[str, ...]) -> None:
        """Put the last message of each of ``keys`` again, in that order (never sent: skipped)."""
        for key in keys:
            payload = self._last.get(key)
            if payload is None:
                continue
            if self._burst is None:
                self._bus.put(key, payload)
            else:
                self._burst.append((key, payload))

    @contextmanager
    def burst(self) -> Iterator[None]:
        """Encode everything first, then put it back to back.

        A tick's messages then leave within microseconds of each other, Zenoh carries them in
        few batches and every receiver wakes once per tick instead of once per message;
        computing between the puts spread a tick over a millisecond of wake-ups on 2 cores.
        """
        self._burst = []
        try:
            yield
            for key, payload in self._burst:
                self._bus.put(key, payload)
        finally:
            self._burst = None
