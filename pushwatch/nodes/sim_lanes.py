"""The simulator's teams: one *lane* per team of the world, on the team's own keys.

A scenario without ``[[teams]]`` is one lane on the run's keys, the simulator of always. With
several teams the world is one (sim/world.py: every team's box, truck and robots in one space)
and the simulator serves each team on its prefix (``pushwatch/<run>/team/<name>/``, keys.py):
its robots' sensors, its clock, its truth and its summary, so a team's agents hear only their
own team; it waits, tick by tick, for every team's commands (lockstep over the world). The
run-level keys carry what spans the teams: the simulator's events, the world's clock and the
run's summary (every team's verdict together).
"""

from __future__ import annotations

from dataclasses import dataclass

from bus_schemas.keys import RunKeys
from bus_schemas.scenario import Scenario
from bus_schemas.team import robot_ids
from pushwatch.bus.outbox import Outbox
from pushwatch.nodes.sim_publish import SimPublisher
from pushwatch.nodes.sim_roles import RoleBook
from pushwatch.nodes.sim_stops import StopBook
from sim.world import World


@dataclass
class Lane:
    """One team as the simulator serves it."""

    name: str  # "" for the one team of a scenario without teams
    scenario: Scenario  # the team's world (Scenario.team_worlds)
    keys: RunKeys  # its prefix
    robots: tuple[str, ...]  # its robots' ids, in the scenario's order
    publish: SimPublisher
    roles: RoleBook
    stops: StopBook
    delivered_tick: int | None = None  # the tick its box reached its truck

    @property
    def label(self) -> str:
        """How an event names the team (nothing for the one team)."""
        return f"team {self.name}: " if self.name else ""


def lanes_of(
    scenario: Scenario, keys: RunKeys, world: World, out: Outbox, *, disturbed: bool
) -> list[Lane]:
    """A lane per team of ``scenario``, the one team's on ``keys`` itself."""
    lanes = []
    for team in scenario.team_worlds():
        own = keys if not team.name else RunKeys(keys.run_id, team.name)
        lanes.append(
            Lane(
                team.name,
                team.scenario,
                own,
                robot_ids(team.scenario.team),
                SimPublisher(out, own, world, team.scenario, disturbed=disturbed, team=team.name),
                RoleBook.of_team(team.scenario.team),
                StopBook(),
            )
        )
    return lanes


class CommandKeys:
    """Each robot's command key under its team's prefix (what the lockstep clock asks the fault
    layer about)."""

    def __init__(self, lanes: list[Lane]) -> None:
        self._keys = {robot: lane.keys for lane in lanes for robot in lane.robots}

    def command(self, robot: str) -> str:
        return self._keys[robot].command(robot)
