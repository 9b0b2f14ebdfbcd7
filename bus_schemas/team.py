"""The team of a scenario as the processes use it: who the robots are, what each can sense,
and who holds which role at the start.

Every process that once knew the fixed three (``watcher``, ``pusher_l``, ``pusher_r``) asks here
instead, so a scenario's ``[[robots]]`` decides how many agents run, which keys the simulator
publishes and which commands it waits for. The table form (``[robots.watcher]`` …) is the three
fixed robots (scenario.LEGACY_TEAM), in the same order, so its runs are unchanged.

Roles here are the *initial* ones (the scenario's); who holds a role later is the role
auction's (agents/roles), once it is wired into the agents.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from bus_schemas.roles import WATCHER_ROLE, Capability, pusher_index, pusher_role
from bus_schemas.scenario import RobotSpec

Team = Sequence[RobotSpec]


class Member(Protocol):
    """What the start roles are read from: a scenario's RobotSpec, or the TeamMember a run's
    WorldDescription carries (a viewer that was not told the scenario)."""

    @property
    def id(self) -> str: ...

    @property
    def role(self) -> str: ...


Roster = Sequence[Member]


def robot_ids(team: Roster) -> tuple[str, ...]:
    """Every robot's id (its process name and key chunk), in the scenario's order."""
    return tuple(robot.id for robot in team)


def with_capability(team: Team, capability: Capability) -> tuple[str, ...]:
    """The robots that have ``capability``, in the scenario's order: the simulator gives each
    ``watch`` robot a lidar and a camera, each ``push`` robot the box-sensing fan."""
    return tuple(robot.id for robot in team if capability in robot.capabilities)


def find(team: Team, robot_id: str) -> RobotSpec | None:
    return next((robot for robot in team if robot.id == robot_id), None)


def initial_holder(team: Roster, role: str) -> str | None:
    """The robot that holds ``role`` at the start, or None (a vacancy)."""
    return next((robot.id for robot in team if robot.role == role), None)


def initial_watcher(team: Roster) -> str | None:
    return initial_holder(team, WATCHER_ROLE)


def pusher_count(team: Roster) -> int:
    """k: the highest pusher role held at the start (scenario_checks makes sure pusher_1 …
    pusher_k are all held, k = ``roles.pushers``); 2 for a team that holds fewer."""
    indices = (pusher_index(robot.role) for robot in team)
    return max((i for i in indices if i is not None), default=2)


def initial_pushers(team: Roster) -> tuple[str | None, str | None]:
    """The holders of pusher_1 (the left, +y) and pusher_k (the right, -y) at the start: the
    outer pair (k = 2: pusher_1 and pusher_2, the paper's q2 and q3)."""
    return initial_holder(team, pusher_role(1)), initial_holder(
        team, pusher_role(pusher_count(team))
    )


def formation_team(team: Roster) -> tuple[str, ...]:
    """Every pusher of the formation at the start, pusher_1 … pusher_k (from the left): the
    virtual robot is their centroid."""
    holders = tuple(initial_holder(team, pusher_role(i)) for i in range(1, pusher_count(team) + 1))
    if any(holder is None for holder in holders):
        raise ValueError("the team has no initial holder of every pusher role")
    return tuple(holder for holder in holders if holder is not None)


def formation_pushers(team: Roster) -> tuple[str, str]:
    """The outer two pushers (pusher_1 and pusher_k), whose figures the formation's are taken
    from where a pair is meant (drive without the box, the scene's pair; the deviation takes
    the centroid of formation_team). scenario_checks makes sure both are held at the start."""
    left, right = initial_pushers(team)
    if left is None or right is None:
        raise ValueError("the team has no initial holder of pusher_1 and pusher_k")
    return left, right
