from __future__ import annotations

import random

from pushwatch.bus.ticks import TickBuffer


def test_tick_buffer_keeps_a_window_and_finds_latest_before() -> None:
    buf: TickBuffer[str] = TickBuffer(keep=3)
    for tick in (0, 1, 2, 5, 7):
        buf.put(tick, f"m{tick}")
    assert buf.latest() == "m7"
    assert not buf.has(2)  # older than 7 - 3
    assert buf.has(5)
    assert buf.latest_at_or_before(6) == (5, "m5")
    assert buf.latest_at_or_before(4) is None


def test_a_late_old_message_does_not_move_latest() -> None:
    buf: TickBuffer[str] = TickBuffer()
    buf.put(4, "four")
    buf.put(3, "three")
    assert buf.latest_tick == 4
    assert buf.get(3) == "three"


class NaiveTickBuffer:
    """The first TickBuffer: scans its dict on every put and every lookup. The reference."""

    def __init__(self, keep: int) -> None:
        self.by_tick: dict[int, str] = {}
        self.keep = keep
        self.latest_tick = -1

    def put(self, tick: int, item: str) -> None:
        self.by_tick[tick] = item
        if tick > self.latest_tick:
            self.latest_tick = tick
            for old in [t for t in self.by_tick if t < tick - self.keep]:
                del self.by_tick[old]

    def latest_at_or_before(self, tick: int) -> tuple[int, str] | None:
        best = max((t for t in self.by_tick if t <= tick), default=None)
        return None if best is None else (best, self.by_tick[best])


def test_tick_buffer_behaves_like_the_naive_one_on_random_arrivals() -> None:
    """In order, duplicated, late, far behind, jumping ahead, negative: the same answers."""
    rng = random.Random(1)
    for _ in range(1500):
        keep = rng.choice([0, 1, 3, 8, 64])
        fast, naive = TickBuffer[str](keep), NaiveTickBuffer(keep)
        tick = rng.randint(-20, 5)
        for _ in range(rng.randint(1, 150)):
            tick += rng.choice([0, 1, 1, 1, 2, 5, -1, -3, 100, -100])
            put = tick if rng.random() < 0.9 else tick - rng.randint(0, 150)
            fast.put(put, str(put))
            naive.put(put, str(put))
            assert fast.latest_tick == naive.latest_tick
            assert fast.latest() == naive.by_tick.get(naive.latest_tick)
            for probe in (put, put - 1, put + 3, put - rng.randint(0, 150)):
                assert fast.latest_at_or_before(probe) == naive.latest_at_or_before(probe)
            for t in range(put - 70, put + 3):
                assert fast.has(t) == (t in naive.by_tick)
                assert fast.get(t) == naive.by_tick.get(t)


def test_a_buffer_set_aside_holds_nothing_until_taken_back_or_cleared() -> None:
    """A sender back after a loss: what it said before waits until its next message says
    whether it restarted (clear: gone) or only lost its link (take_back: the history stands)."""
    buf: TickBuffer[str] = TickBuffer(keep=10)
    for tick in range(5):
        buf.put(tick, f"old{tick}")
    buf.set_aside()
    assert not buf.has(4) and buf.latest_tick == -1 and buf.latest_at_or_before(9) is None
    buf.put(6, "new6")
    buf.take_back()
    assert buf.latest_tick == 6 and buf.get(6) == "new6" and buf.get(3) == "old3"
    assert buf.latest_at_or_before(5) == (4, "old4")
    buf.put(20, "new20")  # the window still prunes what was taken back
    assert not buf.has(6) and buf.latest_at_or_before(19) is None
    buf.set_aside()
    buf.put(21, "life2")
    buf.clear()
    buf.take_back()  # nothing aside any more: a restart's old messages are nobody's
    assert buf.latest_tick == -1 and buf.latest() is None
