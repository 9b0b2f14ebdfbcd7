"""The simulator's side of the role auction: a dead robot replaced is carried off.

The simulator hears every award (``agent/*/role/award``). When a role goes to another robot
while the robot that held it is known to have ended (killed for good by the fault plan: the
simulator's ``ended``), the dead robot's body is taken out of the world — a simplification
(README, "Taking a role over": *carried off*) standing in for what a real team would have to
do about a dead robot parked where the new one must dock. It is announced as an event
(``robot_carried_off``) and in ground truth (``GroundTruth.carried_off``).

It also hears every renewal, spares' included, and so tells — by the same rule as every robot
(agents/roles/unfilled.py) — when a pusher role is *unfilled*: no holder, no spare able to push.
When that role's last holder ended for good, the box can no longer move (the remaining pushers
push it round their own side), and the run ends with a verdict that says so
(:meth:`RoleBook.cannot_push`), instead of standing until the time limit. Likewise it tells
when the watcher role is unfilled *for good* (:meth:`RoleBook.lost_for_good`: everyone who could
fill it has ended), which a degraded team's stop for good ends the run on (sim_stops.py).

Deterministic in lockstep: an award of tick t leaves its announcer before that robot's command
of tick t, so once the simulator holds every command of tick t it holds the awards of t too;
they are applied, in (award tick, announcer) order, before the world steps past t.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from agents.roles.book import HolderBook
from agents.roles.unfilled import Said, unfilled_for_good, unfilled_roles
from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from bus_schemas.roles import pusher_role
from bus_schemas.scenario import RobotSpec


@dataclass
class RoleBook(HolderBook):
    """Who holds which role as the awards and renewals say (agents/roles/book.py: the rule
    ``pushwatch analyze`` replays too), and what every robot last said of itself."""

    rejected: int = 0
    # Every robot's renewals heard, (tick, role), and its newest applied (:meth:`said_up_to`).
    renewals: list[tuple[int, str, str]] = field(default_factory=list)
    said: dict[str, Said] = field(default_factory=dict)

    @classmethod
    def of_team(cls, team: Iterable[RobotSpec]) -> RoleBook:
        return cls.of_holders({robot.role: robot.id for robot in team})

    def wire(self, subscribe: Callable[[str, Callable[[str, bytes], None]], None], keys: RunKeys,
             robots: Iterable[str]) -> None:  # fmt: skip
        for robot in robots:
            subscribe(keys.role_award(robot), self._on_award)
            subscribe(keys.role_renewal(robot), self._on_renewal)

    def _on_award(self, _key: str, payload: bytes) -> None:
        try:
            award = codec.decode(m.RoleAward, payload)
        except codec.DecodeError:
            self.rejected += 1
            return
        self.heard_award(award)

    def _on_renewal(self, _key: str, payload: bytes) -> None:
        try:
            renewal = codec.decode(m.RoleRenewal, payload)
        except codec.DecodeError:
            self.rejected += 1
            return
        self.renewals.append((renewal.header.tick, renewal.robot, renewal.role))
        self.heard_renewal(renewal)

    def said_up_to(self, tick: int) -> dict[str, Said]:
        """Each robot's newest renewal of a tick up to ``tick`` (whatever order they came in)."""
        later = []
        for heard_tick, robot, role in self.renewals:
            if heard_tick > tick:
                later.append((heard_tick, robot, role))
                continue
            last = self.said.get(robot)
            if last is None or heard_tick > last.tick:
                self.said[robot] = Said(heard_tick, role)
        self.renewals = later
        return self.said

    def cannot_push(
        self,
        tick: int,
        robots: Iterable[RobotSpec],
        pushers: int,
        grace_ticks: int,
        ended: set[str],
    ) -> str | None:
        """Why the team can no longer move the box at ``tick``, if it cannot: a pusher role
        unfilled (from the renewals up to tick − 1, as every robot decides) whose last holder
        ended for good. None: it still can, or the holder may come back."""
        team = tuple(robots)
        said = self.said_up_to(tick - 1)
        heard: dict[str, Said | None] = {robot.id: said.get(robot.id) for robot in team}
        capabilities = {robot.id: frozenset(robot.capabilities) for robot in team}
        roles = tuple(pusher_role(i) for i in range(1, pushers + 1))
        for role in unfilled_roles(roles, heard, capabilities, tick, grace_ticks):
            held = self.holders.get(role)
            if held is None or held[1] not in ended:
                continue
            return (
                f"no pusher for {role}: {held[1]} lost for good and no spare left that can push;"
                " the remaining pushers cannot move the box"
            )
        return None

    def lost_for_good(
        self, role: str, tick: int, robots: Iterable[RobotSpec], grace_ticks: int,
        ended: set[str],
    ) -> str | None:  # fmt: skip
        """The robot that last held ``role``, when the role is unfilled at ``tick`` and stays
        so (agents/roles/unfilled.py: everyone who could fill it has ended); else None."""
        team = tuple(robots)
        said = self.said_up_to(tick - 1)
        heard: dict[str, Said | None] = {robot.id: said.get(robot.id) for robot in team}
        capabilities = {robot.id: frozenset(robot.capabilities) for robot in team}
        held = self.holders.get(role)
        if held is None or not unfilled_for_good(
            role, heard, capabilities, tick, grace_ticks, ended
        ):
            return None
        return held[1]
