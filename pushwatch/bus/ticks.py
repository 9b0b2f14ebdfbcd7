"""Tick-indexed inputs as the bus runtime delivers them: what arrived for which control tick,
and what a fault *withheld* (dropped or held: settled, it will not come for that tick).

The fault layer lives in the runtime (pushwatch.bus.faulting); a node's tick loop never asks
it. It asks its buffers: ``has(tick)`` (arrived), ``withheld(tick)`` (settled without arriving)
and :func:`readiness` of a tick's inputs, and it tells :class:`TickInputs` when it starts a tick
(``begin``), so that messages held until then are handed on.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from enum import Enum
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Generic, TypeVar

if TYPE_CHECKING:
    from pushwatch.bus.zenoh_bus import Bus

T = TypeVar("T")


def _never(_tick: int) -> bool:
    return False


class TickBuffer(Generic[T]):
    """Messages by tick, keeping only a window of recent ticks (old ones are never needed).

    Every agent puts and looks up several messages per tick, so both are O(1) in the usual
    case (ticks arriving in order): ``_low`` is a lower bound of the ticks held, so pruning and
    the search for an earlier tick walk down tick numbers instead of scanning the whole dict.
    """

    def __init__(self, keep: int = 64, withheld: Callable[[int], bool] = _never) -> None:
        self._by_tick: dict[int, T] = {}
        self.withheld = withheld  # tick -> True if a fault settled it: it will not arrive
        self._keep = keep
        self._low: int | None = None  # every tick held is >= this (None: nothing put yet)
        self.latest_tick = -1
        self._aside: dict[int, T] | None = None  # see set_aside

    def put(self, tick: int, item: T) -> None:
        self._by_tick[tick] = item
        if self._low is None or tick < self._low:
            self._low = tick
        if tick > self.latest_tick:
            self.latest_tick = tick
            self._prune_below(tick - self._keep)

    def _prune_below(self, floor: int) -> None:
        """Drop every tick < floor."""
        low = self._low
        if low is None or low >= floor:
            return
        by_tick = self._by_tick
        if floor - low <= len(by_tick):
            for old in range(low, floor):
                by_tick.pop(old, None)
        else:  # a jump: fewer entries than tick numbers to walk
            for old in [t for t in by_tick if t < floor]:
                del by_tick[old]
        self._low = floor

    def clear(self) -> None:
        """Forget everything, as if new (a restarted sender's old messages mean nothing)."""
        self._by_tick = {}
        self._low = None
        self.latest_tick = -1
        self._aside = None

    def set_aside(self) -> None:
        """Hold nothing for now, but keep what was held: for a sender that came back, until its
        first message says whether it is a new life (:meth:`clear`: the old messages are
        nobody's) or the same one back from a cut link (:meth:`take_back`)."""
        aside = self._aside or {}
        aside.update(self._by_tick)
        self._aside = aside
        self._by_tick = {}
        self._low = None
        self.latest_tick = -1

    def take_back(self) -> None:
        """What :meth:`set_aside` put aside is held again (what arrived since wins a tick)."""
        aside, self._aside = self._aside, None
        if not aside:
            return
        by_tick = {**aside, **self._by_tick}
        self._by_tick = by_tick
        self._low = min(by_tick)
        self.latest_tick = max(by_tick)
        self._prune_below(self.latest_tick - self._keep)

    def get(self, tick: int) -> T | None:
        return self._by_tick.get(tick)

    def has(self, tick: int) -> bool:
        return tick in self._by_tick

    def as_mapping(self) -> Mapping[int, T]:
        """What is held now, by tick, read-only (a view: it follows later puts)."""
        return MappingProxyType(self._by_tick)

    def latest(self) -> T | None:
        return self._by_tick.get(self.latest_tick)

    def latest_at_or_before(self, tick: int) -> tuple[int, T] | None:
        """The newest (tick, item) at or before ``tick``, or None."""
        by_tick = self._by_tick
        best: int | None
        if tick >= self.latest_tick and self.latest_tick in by_tick:
            best = self.latest_tick  # the usual case: nothing newer is held
        elif self._low is None or tick < self._low:
            best = None
        elif tick - self._low <= len(by_tick):
            best = next((t for t in range(tick, self._low - 1, -1) if t in by_tick), None)
        else:
            best = max((t for t in by_tick if t <= tick), default=None)
        return None if best is None else (best, by_tick[best])


class Readiness(Enum):
    READY = "ready"  # every input of the tick arrived
    BLIND = "blind"  # every input is settled, but a fault withheld one: act blind (stop)
    WAIT = "wait"  # some input may still come


def readiness(tick: int, buffers: Sequence[TickBuffer[Any]]) -> Readiness:
    """Whether a tick's inputs are all in, settled by faults, or still to come."""
    withheld = [buffer.withheld(tick) for buffer in buffers]
    if not all(b.has(tick) or held for b, held in zip(buffers, withheld, strict=True)):
        return Readiness.WAIT
    return Readiness.BLIND if any(withheld) else Readiness.READY


class TickInputs:
    """A receiver's view of the runtime's fault layer, by key and tick.

    The fault layer may be installed after the node is built (``--faults``), so every question
    looks it up when asked. Without one nothing is ever withheld.
    """

    def __init__(self, bus: Bus) -> None:
        self._bus = bus

    def buffer(self, key: str, keep: int = 64) -> TickBuffer[T]:
        """An empty buffer for the messages of ``key``, which knows what faults withheld."""
        return TickBuffer(keep, lambda tick: self.withheld(key, tick))

    def withheld(self, key: str, tick: int) -> bool:
        faults = self._bus.faults
        return faults is not None and faults.withheld(key, tick)

    @property
    def settles_unarrived(self) -> bool:
        """Whether an input may be settled without arriving (a fault plan is in force)."""
        return self._bus.faults is not None

    def begin(self, tick: int, newest_clock_tick: int | None = None) -> None:
        """The receiver starts ``tick``: what faults held until now is handed on.

        ``newest_clock_tick``: the newest clock tick the receiver has seen (an agent; the
        simulator is the clock and passes nothing). Newer than ``tick`` means it is catching up.
        """
        faults = self._bus.faults
        if faults is not None:
            behind = newest_clock_tick is not None and newest_clock_tick > tick
            faults.advance(tick, catching_up=behind, clock_tick=newest_clock_tick)
