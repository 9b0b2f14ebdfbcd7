"""The formation holds while a pusher role is vacant or being taken over (issue 14).

The box moves only when every pusher pushes: one pusher alone turns it about the other's side.
So a pusher acting in its role stops (wheels 0) while any other pusher role of the team has no
holder, or has one that is not at the box yet — its state's mode is one of takeover.py's
TAKEOVER_MODES — and says why. When every holder announces it is at the box the hold ends, and
both pushers start again from the initial formation state (``pusher_tick``'s hook does that, the
way the pair re-forms after a partner's restart), so they decide alike from the next tick on.

``formation_hold`` is the decision, a pure function of this robot's role state and what the
other pusher roles' holders announce; the process shell builds the statuses from the role views
(agents/roles) and the holders' newest states, and passes the result as ``PusherInputs.hold``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from agents.strategy.takeover import TAKEOVER_MODES

HOLD_EVENT = "formation_held"  # PusherEvent kinds of the hook in pusher_tick
REFORM_EVENT = "formation_reformed"


@dataclass(frozen=True, slots=True)
class PusherRoleStatus:
    """Another pusher role of the team, as this robot knows it."""

    role: str
    holder: str | None  # the robot acting in it, None: vacant (its holder lost, no award yet)
    holder_mode: str | None = None  # the mode of the holder's newest state (None: none heard)


@dataclass(frozen=True, slots=True)
class Hold:
    holding: bool
    reason: str = ""


NO_HOLD = Hold(False)


def announces_docked(mode: str | None) -> bool:
    """A holder's state says it is at the box: any mode but taking over (none heard: not)."""
    return mode is not None and mode not in TAKEOVER_MODES


def formation_hold(
    own_acting: bool, others: Sequence[PusherRoleStatus], own_mode: str | None = None
) -> Hold:
    """Whether this pusher must hold the formation this tick, and why (the first reason, in
    the order of ``others``). ``own_mode``: what its own state of tick−1 said (None: the shell
    does not say). A new pusher whose state of tick−1 still said it was taking the role over
    holds too: the others see it at the box only from its state of this tick, so they re-form
    at tick+1, and it re-forms with them, from the same snapshot (tick), not a tick ahead."""
    if not own_acting:
        return Hold(True, "not acting in its role")
    if own_mode in TAKEOVER_MODES:
        return Hold(True, "docked: the team re-forms from its state of this tick")
    for status in others:
        if status.holder is None:
            return Hold(True, f"{status.role} vacant")
        if not announces_docked(status.holder_mode):
            doing = status.holder_mode or "no state yet"
            return Hold(True, f"{status.role} being taken over by {status.holder} ({doing})")
    return NO_HOLD
