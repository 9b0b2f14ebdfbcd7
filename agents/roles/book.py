"""Who holds which role over a run, as its awards and renewals say: the book the simulator
keeps (the formation's figures follow it; a dead robot replaced is carried off by it) and that
``pushwatch analyze`` replays from a recording, so that both name the same holder at the same
tick (pushwatch/nodes/sim_roles.py, pushwatch/analysis/holders.py).

The rule is the auction's own for a robot that hears everything: a claim (award tick, robot)
is due once the tick it was said at has come — an award at its award tick, a renewal by an
award at the renewal's tick — and a newer award fills the role anew (its holder was lost); of
two claims by one award tick the lower robot id stands (agents/roles/claims.py), as every
robot decides after a partition. Claims are applied in (said tick, role, claim tick, robot)
order, so the book does not depend on the order the messages came in.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Self

from bus_schemas import messages as m
from bus_schemas.roles import SPARE


@dataclass(frozen=True, slots=True)
class Claim:
    """That ``robot`` holds ``role`` by the award of ``claim_tick``, as said at ``tick``."""

    tick: int
    role: str
    claim_tick: int
    robot: str


# A change of holder the book made: (role, new holder, previous holder or None).
Change = tuple[str, str, str | None]


@dataclass
class HolderBook:
    holders: dict[str, tuple[int, str]]  # role → (claim tick, robot)
    pending: list[Claim] = field(default_factory=list)

    @classmethod
    def of_holders(cls, start: Mapping[str, str]) -> Self:
        """A book whose roles are held as ``start`` says (role → robot) by the start's claim."""
        return cls({role: (0, robot) for role, robot in start.items() if role != SPARE})

    def heard_award(self, award: m.RoleAward) -> None:
        for grant in award.grants:
            self.pending.append(Claim(award.award_tick, grant.role, award.award_tick, grant.robot))

    def heard_renewal(self, renewal: m.RoleRenewal) -> None:
        if renewal.role != SPARE and renewal.claim_tick > 0:  # the start's claims are known
            self.pending.append(
                Claim(renewal.header.tick, renewal.role, renewal.claim_tick, renewal.robot)
            )

    def heard(self, messages: Iterable[m.RoleRenewal | m.RoleAnnounce | m.RoleAward]) -> None:
        """Every award and renewal of ``messages`` (announcements claim nothing)."""
        for msg in messages:
            if isinstance(msg, m.RoleAward):
                self.heard_award(msg)
            elif isinstance(msg, m.RoleRenewal):
                self.heard_renewal(msg)

    def due(self, tick: int) -> list[Change]:
        """The claims said at ticks up to ``tick``, in a canonical order, applied to the book:
        each change of holder."""
        due = sorted(
            (c for c in self.pending if c.tick <= tick),
            key=lambda c: (c.tick, c.role, c.claim_tick, c.robot),
        )
        self.pending = [c for c in self.pending if c.tick > tick]
        changes: list[Change] = []
        for claim in due:
            before = self.holders.get(claim.role)
            if before is not None and not replaces((claim.claim_tick, claim.robot), before):
                continue
            self.holders[claim.role] = (claim.claim_tick, claim.robot)
            if before is None or before[1] != claim.robot:
                changes.append((claim.role, claim.robot, None if before is None else before[1]))
        return changes

    def holder(self, role: str) -> str | None:
        held = self.holders.get(role)
        return None if held is None else held[1]


def replaces(new: tuple[int, str], old: tuple[int, str]) -> bool:
    """A newer award fills the role anew; of one award tick, the lower robot id stands."""
    return new[0] > old[0] or (new[0] == old[0] and new[1] < old[1])


__all__ = ["Change", "Claim", "HolderBook", "replaces"]
