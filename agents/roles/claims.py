"""Who holds which role, as one robot knows it, and which of two claims stands.

A *claim* is (claim tick, holder): the award tick the holder holds the role by (0 for a role
held from the scenario's start). Of two claims to one role the smaller stands: the earlier
award, then the lower robot id. Every robot applies the same order to the same messages, so
after a partition heals both sides agree on one holder as soon as each has heard the other's
renewal: one tick.

A *view* is a robot's belief about one role. It changes only by evidence (a renewal, an award)
and goes stale by silence: a role whose holder has not been heard for more than the grace
period is vacant. A silent holder is how both a crash (its liveliness gone, in lockstep it sends
nothing from that tick on) and a cut link look to the others, so silence is the one rule.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from bus_schemas.messages import Pose2


@dataclass(frozen=True)
class View:
    holder: str | None  # None: nobody known
    claim_tick: int
    heard_tick: int  # tick of the newest message that said so (its header's: the sender's tick)
    station: Pose2  # where the role is done from: the holder's newest pose

    @property
    def claim(self) -> tuple[int, str]:
        return (self.claim_tick, self.holder or "")


def claim_stands(new: tuple[int, str], old: tuple[int, str]) -> bool:
    """Whether claim ``new`` beats ``old``: earlier award tick, then lower robot id."""
    return new < old


def vacant(view: View, tick: int, grace_ticks: int) -> bool:
    return view.holder is None or tick - view.heard_tick > grace_ticks


def observed(
    view: View,
    holder: str,
    claim_tick: int,
    heard_tick: int,
    station: Pose2 | None,
    *,
    tick: int,
    grace_ticks: int,
) -> View:
    """``view`` after hearing that ``holder`` holds the role by ``claim_tick``.

    The holder it names speaks for itself (its newest claim counts, e.g. after a restart);
    another holder replaces it only with a claim that stands, or when the role is vacant.
    """
    if view.holder == holder:
        if heard_tick < view.heard_tick:
            return view
        return replace(
            view, claim_tick=claim_tick, heard_tick=heard_tick, station=station or view.station
        )
    if vacant(view, tick, grace_ticks) or claim_stands((claim_tick, holder), view.claim):
        return View(holder, claim_tick, heard_tick, station or view.station)
    return view
