"""A role lost with nobody left to take it: what tells a team to degrade (issue 14).

A role is *unfilled* at tick k when, from the renewals heard up to k − 1,

* nobody holds it: no robot's newest renewal within the grace period says it acts in it, and
* nobody can take it: no robot able to hold it (its capability) says, within the grace
  period, that it is a spare. A robot that holds another role does not bid (auction.py), and a
  robot silent for the grace is as lost as the holder.

Both are what the auction itself goes by (silence for the grace is the one rule, claims.py),
from the very messages every robot waits for in lockstep (the renewals of k − 1, role_seat.py),
so every robot of the team — and the simulator, which hears them too — finds a role unfilled at
the same tick. A spare heard again (back from a cut link, restarted) makes the role fillable at
once; the auction, re-announcing every ``RETRY_TICKS``, then awards it.

Within the first grace period of a run nothing is unfilled: every robot of the scenario holds
its start role by claim 0 until it has been silent that long.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass

from bus_schemas.roles import SPARE, needed_capability


@dataclass(frozen=True, slots=True)
class Said:
    """A robot's newest renewal heard: its tick and the role it said it acts in."""

    tick: int
    role: str  # a role, or SPARE


def unfilled(
    role: str,
    said: Mapping[str, Said | None],
    capabilities: Mapping[str, frozenset[str]],
    tick: int,
    grace_ticks: int,
) -> bool:
    """Whether ``role`` has no holder and no spare able to take it at ``tick`` (module doc).

    ``said`` holds each other robot's newest renewal at or before ``tick − 1`` (None: none
    heard), ``capabilities`` every robot's. The caller holds a role itself, or is a spare that
    would bid: it is not in ``said``."""
    if tick <= grace_ticks:
        return False
    need = needed_capability(role)
    for robot, last in said.items():
        if last is None or tick - last.tick > grace_ticks:
            continue  # silent: lost, as far as the team can tell
        if last.role == role:
            return False
        if last.role == SPARE and need in capabilities.get(robot, frozenset()):
            return False
    return True


def unfilled_for_good(
    role: str,
    said: Mapping[str, Said | None],
    capabilities: Mapping[str, frozenset[str]],
    tick: int,
    grace_ticks: int,
    ended: Collection[str],
) -> bool:
    """Whether ``role`` is :func:`unfilled` at ``tick`` and stays so: every robot that could
    still fill it — silent, and holding it or able to — has ``ended`` (killed for good, as only
    the fault plan's author knows: a silent robot may be behind a cut link). ``said`` holds
    every robot's newest renewal, as for :func:`unfilled`."""
    if not unfilled(role, said, capabilities, tick, grace_ticks):
        return False
    need = needed_capability(role)
    for robot, last in said.items():
        could = last is None or last.role == role or need in capabilities.get(robot, frozenset())
        holds_another = last is not None and last.role not in (role, SPARE)
        if could and not holds_another and robot not in ended:
            return False
    return True


def unfilled_roles(
    roles: tuple[str, ...],
    said: Mapping[str, Said | None],
    capabilities: Mapping[str, frozenset[str]],
    tick: int,
    grace_ticks: int,
) -> tuple[str, ...]:
    """Of ``roles``, those :func:`unfilled` at ``tick``, in their order."""
    return tuple(r for r in roles if unfilled(r, said, capabilities, tick, grace_ticks))


__all__ = ["Said", "unfilled", "unfilled_for_good", "unfilled_roles"]
