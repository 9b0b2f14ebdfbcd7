"""Small bookkeeping for tick-indexed inputs: what arrived for which control tick."""

from __future__ import annotations

from typing import Generic, TypeVar

T = TypeVar("T")


class TickBuffer(Generic[T]):
    """Messages by tick, keeping only a window of recent ticks (old ones are never needed).

    Every agent puts and looks up several messages per tick, so both are O(1) in the usual
    case (ticks arriving in order): ``_low`` is a lower bound of the ticks held, so pruning and
    the search for an earlier tick walk down tick numbers instead of scanning the whole dict.
    """

    def __init__(self, keep: int = 64) -> None:
        self._by_tick: dict[int, T] = {}
        self._keep = keep
        self._low: int | None = None  # every tick held is >= this (None: nothing put yet)
        self.latest_tick = -1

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
        self._by_tick.clear()
        self._low = None
        self.latest_tick = -1

    def get(self, tick: int) -> T | None:
        return self._by_tick.get(tick)

    def has(self, tick: int) -> bool:
        return tick in self._by_tick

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
