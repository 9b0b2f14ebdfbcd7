"""A robot that won the watcher role drives ahead of the formation and maps again (issue 14).

It starts from wherever it is with an **empty map** (what the lost watcher mapped went with it;
the pushers' last perception is theirs) and:

* maps and tracks the destination on every tick from the first (watcher_perceive), while it
  drives to the watcher's **station** — ahead of the box on its way (``watcher_station``, or the
  last holder's last pose from the role's RoleStation) — on a route (routes.py) round the box's
  footprint and the pushers (from their newest states: the box is ahead of their midpoint) and
  the clusters it has mapped so far;
* shares its perception **without a destination** until it is at the station: a pusher decides
  only from a perception with a destination (pusher_tick.usable_perception), so the pushers do
  not go on from a map that covers only the way the new watcher came. Meanwhile they go on with
  the last perception of the lost watcher while it is fresh, and stop when it is stale (2 s) —
  the existing stale-perception stop;
* at the station (``READY_WITHIN_M``) it is the watcher: from that tick on ``watcher_tick`` with
  the map it has made, as a watcher from the start (an event says so).

A blind tick stops, as watcher_tick's does.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from agents.strategy.geometry import Point, Pose, distance, to_world, virtual_robot
from agents.strategy.mapping import PerceptionView
from agents.strategy.routes import (
    Polygon,
    cluster_polygons,
    disc_polygon,
    grown,
    plan_route,
    rectangle,
)
from agents.strategy.routes import drive_wheels as steer
from agents.strategy.watcher import (
    WatcherMemory,
    initial_watcher_memory,
    watcher_perceive,
    watcher_perception,
)
from agents.strategy.watcher_tick import WatcherConfig, WatcherOutput, WatcherReadings, watcher_tick
from agents.strategy.wheels import STOPPED, WheelSpeeds
from bus_schemas.scenario import BoxSpec, StrategyParams

READY_WITHIN_M = 0.3
WATCHER_AHEAD_M = 1.1  # beyond the box's front edge (agents/roles/stations.py: the same)
BOX_MARGIN_M = 0.2
ROBOT_MARGIN_M = 0.15
OBSTACLE_MARGIN_M = 0.25
SLOW_WITHIN_M = 0.6
MIN_FRACTION = 0.25
TAKEOVER_MODE = "takeover_watcher"  # its state's mode until it is at the station


@dataclass(frozen=True, slots=True)
class WatcherTakeoverMemory:
    watcher: WatcherMemory
    started_tick: int | None = None
    ready_tick: int | None = None
    # The pushers' poses (left, right) of the last tick both were at the box: where the
    # formation stands while a pusher role is vacant or its new holder not docked yet.
    pair: tuple[Pose, Pose] | None = None


def initial_watcher_takeover_memory(params: StrategyParams) -> WatcherTakeoverMemory:
    return WatcherTakeoverMemory(initial_watcher_memory(params))


@dataclass(frozen=True, slots=True)
class WatcherTakeoverOutput:
    memory: WatcherTakeoverMemory
    output: WatcherOutput  # wheels, the perception to share, the mode to say
    events: tuple[tuple[str, str], ...] = ()  # (kind, detail)


def watcher_station(pushers: tuple[Pose, ...], box: BoxSpec, robot_radius_m: float) -> Pose:
    """Ahead of the box on the formation's heading, where the scenario puts the watcher: the
    box's front edge plus WATCHER_AHEAD_M, from the pushers' newest poses."""
    vir = _centroid(pushers)
    at = to_world(vir, Point(x_m=robot_radius_m + box.depth_m + WATCHER_AHEAD_M, y_m=0.0))
    return Pose(x_m=at.x_m, y_m=at.y_m, theta_rad=vir.theta_rad)


def takeover_station(
    pushers: tuple[Pose, ...],
    box: BoxSpec,
    robot_radius_m: float,
    memory: WatcherTakeoverMemory,
    fallback: Pose,
    *,
    at_box: bool = True,
) -> Pose:
    """Where the new watcher drives to: ahead of the pair (``watcher_station``) while both
    pushers are at the box (``at_box``: their poses are the pair's); else ahead of the pair
    as it last was at the box (the formation holds meanwhile); ``fallback`` (the role's
    RoleStation) only before it ever knew a pair at the box.

    *Why:* the fallback is the watcher role's holder's newest pose, which after the award is
    the new watcher's own: with a pusher role vacant it was "at its station" at once, wherever
    it was (``two_deaths``: at (−0.7, 2.8), 4 m behind the box; it then had to scout the
    formation's whole corridor from behind it), and a pose of a holder still on its way to
    the box put the station anywhere."""
    if at_box and len(pushers) == 2:
        return watcher_station(pushers, box, robot_radius_m)
    if memory.pair is not None:
        return watcher_station(memory.pair, box, robot_radius_m)
    return fallback


def _centroid(pushers: tuple[Pose, ...]) -> Pose:
    if len(pushers) == 2:
        return virtual_robot(pushers[0], pushers[1])
    return pushers[0]  # k > 2 is issue 14's item 5: the centroid there


def watcher_takeover_tick(
    config: WatcherConfig,
    box: BoxSpec,
    tick: int,
    readings: WatcherReadings | None,
    station: Pose,
    pushers: tuple[Pose, ...],
    memory: WatcherTakeoverMemory,
    *,
    at_box: bool = True,
) -> WatcherTakeoverOutput:
    """One tick of the new watcher (see the module docstring); ``pushers``: their newest poses,
    ``at_box``: both are at the box (a pusher role's new holder may still be on its way)."""
    if memory.ready_tick is not None:
        out = watcher_tick(config, tick, readings, (), memory.watcher)
        return WatcherTakeoverOutput(replace(memory, watcher=out.memory), out)
    events: tuple[tuple[str, str], ...] = ()
    if at_box and len(pushers) == 2:
        memory = replace(memory, pair=(pushers[0], pushers[1]))
    if memory.started_tick is None:
        memory = replace(memory, started_tick=tick)
        events = (("watcher_takeover_started", f"at tick {tick}, empty map"),)
    watcher = memory.watcher
    if readings is None or readings.pose is None:
        return WatcherTakeoverOutput(memory, _output(watcher, STOPPED, None), events)
    pose = readings.pose
    watcher = watcher_perceive(
        watcher, pose, readings.scan, readings.sighting, tick, readings.dt_s, config.params
    )
    if distance(pose, station) <= READY_WITHIN_M:
        memory = replace(memory, watcher=watcher, ready_tick=tick)
        ready = ("watcher_ready", f"at its station at tick {tick}: sharing the destination")
        return WatcherTakeoverOutput(
            memory, _output(watcher, STOPPED, pose, ready=True), (*events, ready)
        )
    obstacles = _obstacles(config, box, pushers, memory.pair, watcher)
    route = plan_route(
        Point(x_m=pose.x_m, y_m=pose.y_m), Point(x_m=station.x_m, y_m=station.y_m), obstacles
    )
    wheels = STOPPED
    if route:
        fraction = max(min(distance(pose, station) / SLOW_WITHIN_M, 1.0), MIN_FRACTION)
        wheels = steer(pose, route[0], config.robot, fraction)
    memory = replace(memory, watcher=watcher)
    return WatcherTakeoverOutput(memory, _output(watcher, wheels, pose), events)


def _obstacles(
    config: WatcherConfig,
    box: BoxSpec,
    pushers: tuple[Pose, ...],
    pair: tuple[Pose, Pose] | None,
    watcher: WatcherMemory,
) -> tuple[Polygon, ...]:
    """The box's footprint ahead of the pair at the box (as it last was there, ``pair``; else
    ahead of the pushers' centroid), a disc round every pusher where it is, the clusters."""
    radius = config.robot.radius_m
    polygons: list[Polygon] = []
    if pushers:
        vir = virtual_robot(*pair) if pair is not None else _centroid(pushers)
        centre = to_world(vir, Point(x_m=radius + box.depth_m / 2.0, y_m=0.0))
        footprint = rectangle(
            Pose(x_m=centre.x_m, y_m=centre.y_m, theta_rad=vir.theta_rad),
            box.depth_m / 2.0,
            box.width_m / 2.0,
        )
        polygons.append(grown(footprint, radius + BOX_MARGIN_M))
        polygons += [
            disc_polygon(Point(x_m=p.x_m, y_m=p.y_m), 2 * radius + ROBOT_MARGIN_M) for p in pushers
        ]
    points = watcher_perception(watcher).obstacle_points
    return (*polygons, *cluster_polygons(points, radius + OBSTACLE_MARGIN_M))


def _output(
    watcher: WatcherMemory, wheels: WheelSpeeds, pose: Pose | None, *, ready: bool = False
) -> WatcherOutput:
    """What it says: its map, and the destination only once it is at its station."""
    view = watcher_perception(watcher)
    if not ready:
        view = PerceptionView(None, 0.0, 0.0, view.obstacle_points, view.coverage)
    return WatcherOutput(watcher, wheels, view, TAKEOVER_MODE, pose)
