"""The two-team world the tests use, every key of a team, and a robot's subscriptions."""

from __future__ import annotations

from typing import Any

from bus_schemas.keys import SIMULATOR, RunKeys
from bus_schemas.scenario import AgentView, Scenario, load, load_agent_view, resolve
from pushwatch.nodes.agent_shell import crew_of
from pushwatch.nodes.robot import Robot

TWO_TEAMS = resolve("two_teams")


def two_teams() -> Scenario:
    return load(str(TWO_TEAMS))


def team_view(robot: str) -> tuple[str, AgentView]:
    return load_agent_view(str(TWO_TEAMS)).for_robot(robot)


def team_keys(keys: RunKeys, robots: list[str]) -> list[str]:
    """Every key anyone publishes in a team whose robots are ``robots``."""
    found = [keys.clock, keys.truth, keys.disturbance, keys.world, keys.summary]
    for process in (*robots, SIMULATOR, "recorder", "launcher"):
        found += [keys.events(process), keys.faults(process), keys.alive(process)]
    for robot in robots:
        found += [keys.pose(robot), keys.lidar(robot), keys.target(robot), keys.end(robot)]
        found += [keys.box_sensing(robot), keys.command(robot), keys.state(robot)]
        found += [keys.perception_of(robot), keys.role_announce(robot), keys.role_bid(robot)]
        found += [keys.role_award(robot), keys.role_renewal(robot)]
    return found


class Tap:
    """A bus that remembers what a node subscribes to and declares; with ``bus`` it passes
    everything on to that real bus and remembers each key delivered to the node."""

    def __init__(self, bus: Any = None) -> None:
        self._bus = bus
        self.subscriptions: list[str] = []
        self.watched: list[str] = []
        self.declared: list[str] = []
        self.delivered: list[str] = []

    def subscribe(self, key_expr: str, handler: Any) -> None:
        self.subscriptions.append(key_expr)
        if self._bus is not None:

            def tapped(key: str, payload: bytes) -> None:
                self.delivered.append(key)
                handler(key, payload)

            self._bus.subscribe(key_expr, tapped)

    def watch_alive(self, key_expr: str, handler: Any) -> None:
        self.watched.append(key_expr)
        if self._bus is not None:

            def tapped(key: str, alive: bool) -> None:
                self.delivered.append(key)
                handler(key, alive)

            self._bus.watch_alive(key_expr, tapped)

    def declare_alive(self, key: str) -> None:
        self.declared.append(key)
        if self._bus is not None:
            self._bus.declare_alive(key)

    def __getattr__(self, name: str) -> Any:
        if self._bus is not None:
            return getattr(self._bus, name)
        return lambda *args, **kwargs: None


def wired_robot(robot: str, run_id: str, tap: Tap) -> Robot:
    """``robot`` of the two-team world, as `pushwatch agent` makes it, wired on ``tap``."""
    team, view = team_view(robot)
    node = Robot(tap, RunKeys(run_id, team), view, crew_of(view, robot))  # type: ignore[arg-type]
    node.wire()
    return node
