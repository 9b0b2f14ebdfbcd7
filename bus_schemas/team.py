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

from bus_schemas.roles import WATCHER_ROLE, Capability, pusher_role
from bus_schemas.scenario import RobotSpec

Team = Sequence[RobotSpec]


def robot_ids(team: Team) -> tuple[str, ...]:
    """Every robot's id (its process name and key chunk), in the scenario's order."""
    return tuple(robot.id for robot in team)


def with_capability(team: Team, capability: Capability) -> tuple[str, ...]:
    """The robots that have ``capability``, in the scenario's order: the simulator gives each
    ``watch`` robot a lidar and a camera, each ``push`` robot the box-sensing fan."""
    return tuple(robot.id for robot in team if capability in robot.capabilities)


def find(team: Team, robot_id: str) -> RobotSpec | None:
    return next((robot for robot in team if robot.id == robot_id), None)


def initial_holder(team: Team, role: str) -> str | None:
    """The robot that holds ``role`` at the start, or None (a vacancy)."""
    return next((robot.id for robot in team if robot.role == role), None)


def initial_watcher(team: Team) -> str | None:
    return initial_holder(team, WATCHER_ROLE)


def initial_pushers(team: Team) -> tuple[str | None, str | None]:
    """The holders of pusher_1 (the left, +y) and pusher_2 (the right, -y) at the start."""
    return initial_holder(team, pusher_role(1)), initial_holder(team, pusher_role(2))


def formation_pushers(team: Team) -> tuple[str, str]:
    """The two pushers the formation's figures are taken from (deviation, drive without the
    box): the initial holders of pusher_1 and pusher_2. scenario_checks makes sure both are
    held at the start."""
    left, right = initial_pushers(team)
    if left is None or right is None:
        raise ValueError("the team has no initial holder of pusher_1 and pusher_2")
    return left, right
