"""Roles and capabilities: the names a scenario, the role messages and the auction share.

A *role* is what a robot does in the team: ``watcher``, or ``pusher_<i>`` for pusher i of k
(i = 1 … k, numbered from the box's left, +y, to its right, -y, as seen along its heading). A
robot holding no role is a *spare* (``spare`` in a scenario and in a renewal). A robot can take a
role only if it has the capability the role needs (``watch`` for the watcher: the lidar and the
camera; ``push`` for a pusher: the box-sensing fan in front).

With k = 2 the pusher roles are the paper's q2 and q3: ``pusher_1`` is the process today named
``pusher_l``, ``pusher_2`` is ``pusher_r``.
"""

from __future__ import annotations

import re
from typing import Literal

WATCHER_ROLE = "watcher"
SPARE = "spare"  # holding no role
PUSHER_ROLE_PREFIX = "pusher_"
MAX_PUSHERS = 8  # k ≤ 8: with the watcher and spares, within a team of 16 (MAX_ROBOTS)

Capability = Literal["watch", "push"]
CAPABILITIES: tuple[Capability, ...] = ("watch", "push")
# A role on the wire and in a scenario: the watcher, a pusher by its index, or none.
ROLE_PATTERN = r"^(watcher|spare|pusher_[1-9][0-9]*)$"
_PUSHER = re.compile(r"^pusher_([1-9][0-9]*)$")


def pusher_role(index: int) -> str:
    """The role of pusher ``index`` (1-based, from the left)."""
    return f"{PUSHER_ROLE_PREFIX}{index}"


def pusher_index(role: str) -> int | None:
    """``pusher_3`` → 3; None for any other role."""
    match = _PUSHER.match(role)
    return int(match.group(1)) if match else None


def team_roles(pushers: int) -> tuple[str, ...]:
    """Every role of a team with ``pushers`` pushers, in the order vacancies are filled: the
    pushers first (the box moves only when every one of them pushes; a team without its
    watcher can still go on with the last map while that is safe), then the watcher."""
    return (*(pusher_role(i) for i in range(1, pushers + 1)), WATCHER_ROLE)


def needed_capability(role: str) -> Capability:
    """What a robot must be able to do to hold ``role`` (not the spare's: it needs none)."""
    if role == WATCHER_ROLE:
        return "watch"
    if pusher_index(role) is not None:
        return "push"
    raise ValueError(f"{role!r} is no role a robot holds")
