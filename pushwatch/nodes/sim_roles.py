"""The simulator's side of the role auction: a dead robot replaced is carried off.

The simulator hears every award (``agent/*/role/award``). When a role goes to another robot
while the robot that held it is known to have ended (killed for good by the fault plan: the
simulator's ``ended``), the dead robot's body is taken out of the world — a simplification
(README, "Taking a role over": *carried off*) standing in for what a real team would have to
do about a dead robot parked where the new one must dock. It is announced as an event
(``robot_carried_off``) and in ground truth (``GroundTruth.carried_off``).

Deterministic in lockstep: an award of tick t leaves its announcer before that robot's command
of tick t, so once the simulator holds every command of tick t it holds the awards of t too;
they are applied, in (award tick, announcer) order, before the world steps past t.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from bus_schemas.roles import SPARE
from bus_schemas.scenario import RobotSpec


@dataclass
class RoleBook:
    """Who holds which role as the awards say, and the awards not applied yet."""

    holders: dict[str, str]  # role → robot
    pending: list[m.RoleAward] = field(default_factory=list)
    rejected: int = 0

    @classmethod
    def of_team(cls, team: Iterable[RobotSpec]) -> RoleBook:
        return cls({robot.role: robot.id for robot in team if robot.role != SPARE})

    def wire(self, subscribe: Callable[[str, Callable[[str, bytes], None]], None], keys: RunKeys,
             robots: Iterable[str]) -> None:  # fmt: skip
        for robot in robots:
            subscribe(keys.role_award(robot), self._on_award)

    def _on_award(self, _key: str, payload: bytes) -> None:
        try:
            self.pending.append(codec.decode(m.RoleAward, payload))
        except codec.DecodeError:
            self.rejected += 1

    def due(self, tick: int) -> list[tuple[str, str, str | None]]:
        """The grants of the awards of ticks up to ``tick``, in a canonical order, applied to
        the book: (role, new holder, previous holder)."""
        due = sorted(
            (a for a in self.pending if a.award_tick <= tick),
            key=lambda a: (a.award_tick, a.announcer, a.auction_tick),
        )
        self.pending = [a for a in self.pending if a.award_tick > tick]
        changes = []
        for award in due:
            for grant in award.grants:
                before = self.holders.get(grant.role)
                if before != grant.robot:
                    self.holders[grant.role] = grant.robot
                    changes.append((grant.role, grant.robot, before))
        return changes
