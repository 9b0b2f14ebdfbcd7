"""Which perception both pushers decide from, when either may have lost some.

Perception loss is decided at each receiving pusher independently, so at a given tick the two
may hold different perceptions; deciding each from its own newest one makes their formation
decisions differ (a mode, a turn start, an avoidance side), and the difference can last: the
formation state each carries on is no longer the other's. So neither uses its own newest:

* each pusher **announces** in its AgentState of tick k the perception ticks it holds, up to
  k−1: the newest (``newest_tick``) and which of the ``HELD_WINDOW_TICKS`` ticks below it
  (``mask``, bit i ⇒ newest − 1 − i). The state of k leaves once the perception of k−1 is
  settled (arrived or withheld by a fault), so in lockstep the announcement is deterministic;
* at tick k each pusher decides from the **newest tick in both announcements of tick k−1** —
  its own and its partner's. Both pushers compute the same intersection from the same two
  messages, so they decide from the same perception, and the same poses (also from those two
  states): the same inputs, the same formation state, the same mode — without a message of the
  own tick, at the cost of one tick (without loss: the perception of k−2, not k−1);
* **the partner's state of k−1 is missing** (lost or late): its newest announcement stands in,
  and every tick newer than that is taken as held by the partner (loss is the exception): the
  pusher falls back to its own newest when that is newer. The two can then decide one tick
  from different perceptions — only at ticks whose partner state is missing, and only when the
  guess was wrong. (Older than ``partner_stale_ticks``, or gone: the formation halts anyway.)

* **no perception both hold is fresh** (within ``perception_stale_ticks``) once they have
  started (decided from one both hold before): each falls back to its own newest, as if
  alone. Both see that at the same tick (the intersection is the same for both), so both fall
  back together and come back together; meanwhile they may decide from different
  perceptions. With independent loss p at each pusher a given tick is held by both
  with probability (1−p)², so this is rare at moderate loss (40 %: no common tick in 20 ticks
  with probability 0.64²⁰ ≈ 10⁻⁴) and what keeps the team moving at very high loss (90 %: a
  common tick every 100 ticks on average, longer than the 2 s a perception stays fresh), where
  without it the formation would stand still.

Starting needs a perception both hold as well, so both leave STOP at the same tick.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Final

# The window below the newest tick an announcement covers: longer than the default
# perception_stale_ticks (20), so a perception both hold is found while it is still fresh.
HELD_WINDOW_TICKS: Final = 32


@dataclass(frozen=True, slots=True)
class HeldPerceptions:
    """The perception ticks one pusher announced that it holds."""

    newest_tick: int = -1  # -1: none
    mask: int = 0  # bit i set: it also holds newest_tick - 1 - i (i < HELD_WINDOW_TICKS)

    def holds(self, tick: int) -> bool:
        if self.newest_tick < 0 or tick > self.newest_tick:
            return False
        below = self.newest_tick - 1 - tick
        return below < 0 or (below < HELD_WINDOW_TICKS and bool(self.mask >> below & 1))

    def ticks(self) -> Iterator[int]:
        """The ticks held, newest first."""
        if self.newest_tick < 0:
            return
        yield self.newest_tick
        for below in range(min(HELD_WINDOW_TICKS, self.newest_tick)):
            if self.mask >> below & 1:
                yield self.newest_tick - 1 - below


NOTHING_HELD: Final = HeldPerceptions()


def held_perceptions(ticks: Iterable[int]) -> HeldPerceptions:
    """The announcement for these held ticks: the newest and the window below it."""
    held = sorted(set(ticks), reverse=True)
    if not held or held[0] < 0:
        return NOTHING_HELD
    newest = held[0]
    mask = 0
    for tick in held[1:]:
        below = newest - 1 - tick
        if below >= HELD_WINDOW_TICKS or tick < 0:
            break
        mask |= 1 << below
    return HeldPerceptions(newest, mask)


def agreed_perception_tick(
    own: HeldPerceptions, partner: HeldPerceptions | None, partner_current: bool
) -> int | None:
    """The perception tick to decide from: the newest in both announcements.

    ``own`` and ``partner`` are the two pushers' announcements in their states of tick k−1;
    ``partner_current`` False means the partner's of k−1 is missing and ``partner`` is its
    newest older one (None: none at all): then every tick newer than what it announced counts
    as held by it. None: no perception both hold (the formation does not move).
    """
    return agreed_among(own, ((partner, partner_current),))


# What one other pusher announced, as the agreement reads it: its announcement in its newest
# state at or before tick k−1 (None: none at all) and whether that state is of k−1.
Announcement = tuple[HeldPerceptions | None, bool]


def agreed_among(own: HeldPerceptions, others: Sequence[Announcement]) -> int | None:
    """The newest perception tick in every pusher's announcement of tick k−1, for k ≥ 2: this
    pusher's ``own`` and each other's (the rule of :func:`agreed_perception_tick` for every one
    of them: a missing state's newest announcement stands in, with every newer tick counted as
    held). Every pusher intersects the same k announcements, so all k decide from the same
    perception; k = 2 is the pair's rule exactly."""
    for tick in own.ticks():
        if all(_counts_as_held(held, current, tick) for held, current in others):
            return tick
    return None


def _counts_as_held(held: HeldPerceptions | None, current: bool, tick: int) -> bool:
    if held is None:
        held, current = NOTHING_HELD, False
    return held.holds(tick) or (not current and tick > held.newest_tick)


@dataclass(frozen=True, slots=True)
class PerceptionChoice:
    tick: int | None  # the perception to decide from (None: none)
    agreed: bool  # True: one both announced; False: the own newest (or none)


def perception_tick_to_use(
    tick: int,
    own: HeldPerceptions,
    partner: HeldPerceptions | None,
    partner_current: bool,
    stale_ticks: int,
    started: bool,
    peers: Sequence[Announcement] = (),
) -> PerceptionChoice:
    """The perception tick to decide ``tick`` from: the newest both announced (see
    :func:`agreed_perception_tick`; with k > 2 pushers the newest all k announced, the
    ``peers`` being the pushers other than the two: :func:`agreed_among`) while it is fresh
    (at most ``stale_ticks`` before tick−1); else, once ``started`` (an agreed one was used
    before), the own newest. Before the start there is no fallback: all start from a
    perception all hold. Freshness of a fallback is the caller's fail safe."""
    agreed = agreed_among(own, ((partner, partner_current), *peers))
    if agreed is not None and tick - 1 - agreed <= stale_ticks:
        return PerceptionChoice(agreed, True)
    if started and own.newest_tick >= 0:
        return PerceptionChoice(own.newest_tick, False)
    return PerceptionChoice(None, False)


__all__ = [
    "HELD_WINDOW_TICKS",
    "NOTHING_HELD",
    "HeldPerceptions",
    "PerceptionChoice",
    "agreed_among",
    "agreed_perception_tick",
    "held_perceptions",
    "perception_tick_to_use",
]
