"""A robot that won a pusher role drives to the vacant side of the box and docks (issue 14).

``takeover_tick(config, inputs, memory)``, like the other ticks: inputs in, wheels, memory and
events out; no clock, bus or randomness. Until it reports docked the robot is *taking over*: its
state's mode is one of ``TAKEOVER_MODES`` (vacancy.py tells the other pushers from it that the
formation must hold); from the tick after it docked the shell runs ``pusher_tick`` for it.

**Where to dock.** The vacant role's place in the box frame (``dock_in_box``) and, if a pusher
still holds its role, that pusher's place (``partner_in_box``): the dock pose is the partner's
pose moved by the difference, so the new pusher ends at the formation's spacing from the partner
it will push with, facing as it does. Without a partner (every pusher role vacant) the vacant
role's station stands in: its last holder's last pose (RoleStation). The box's footprint follows
from the dock pose and ``dock_in_box``; nobody reads ground truth.

**How.** (the mode table below)

* APPROACH: a route (routes.py) to the approach point, ``APPROACH_BACK_M`` straight behind the
  dock pose, round the box's footprint, every pusher still at the box and the clusters of the
  shared map, each grown by the robot's radius and a margin; full speed, slowing near the point;
* DOCK: along the docking line (through the dock pose, along its heading) at a carrot
  ``DOCK_LOOKAHEAD_M`` ahead, slowing with the gap its own box fan measures (the fan sees the
  box within 1 m) down to a creep, so that contact does not shove the box;
* DOCKED: at the box (touching, or the fan's gap within ``DOCKED_GAP_M``): wheels 0, for good;
* BLOCKED: no route (the approach point inside an obstacle, or walled in): wheels 0 until one
  appears; the robot says why.

Off the docking line by more than ``OFF_LINE_M`` (or pushed back beyond the approach point)
it approaches again. Events: ``takeover_started`` (first tick), ``docked`` (with both ticks),
``takeover_blocked``. A blind tick (own pose or fan withheld) stops, memory unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Final

from agents.strategy.geometry import Point, Pose, distance, to_local, to_world
from agents.strategy.pusher import box_gap_m, box_seen
from agents.strategy.routes import (
    Polygon,
    cluster_polygons,
    disc_polygon,
    grown,
    plan_route,
    rectangle,
)
from agents.strategy.routes import drive_wheels as steer
from agents.strategy.wheels import STOPPED, PusherSide, WheelSpeeds, side_sign, station_offset_m
from bus_schemas.messages import BoxSensing
from bus_schemas.scenario import BoxSpec, RobotParams

APPROACH_BACK_M = 0.7  # the approach point, behind the dock pose
APPROACH_TOLERANCE_M = 0.15  # this near the approach point it docks
BOX_MARGIN_M = 0.15  # the route's clearance to the box, beyond the robot's radius
ROBOT_MARGIN_M = 0.15  # ... to another robot, beyond both radii
OBSTACLE_MARGIN_M = 0.2  # ... to a mapped cluster's bounding box (the map is 5 cm cells)
SLOW_WITHIN_M = 0.5  # it slows within this of the approach point
MIN_APPROACH_FRACTION = 0.25
DOCK_LOOKAHEAD_M = 0.3
DOCK_SLOW_WITHIN_M = 0.5  # along the docking line it slows with the remaining gap ...
DOCK_CREEP_FRACTION = 0.1  # ... to this share of top speed (4 cm/s for the paper's robots)
DOCKED_GAP_M = 0.01
OFF_LINE_M = 0.3
CORRIDOR_M = 0.1  # already on the docking line, facing along it, behind the box: dock


class TakeoverMode(StrEnum):
    """The value is what the robot's AgentState.mode says while it takes a pusher role over."""

    APPROACH = "takeover_approach"
    DOCK = "takeover_dock"
    DOCKED = "takeover_docked"
    BLOCKED = "takeover_blocked"


# What the partner's state says while the new pusher is not at the box yet (vacancy.py).
TAKEOVER_MODES: Final = frozenset({TakeoverMode.APPROACH, TakeoverMode.DOCK, TakeoverMode.BLOCKED})


class TakeoverEvent(StrEnum):
    AT_APPROACH = "at_approach"  # at the approach point, or already on the docking line
    CONTACT = "contact"  # at the box
    OFF_LINE = "off_line"  # lost the docking line
    NO_ROUTE = "no_route"
    ROUTE = "route"  # a route exists (again)
    NONE = "none"


TAKEOVER_TRANSITIONS: Final[dict[tuple[TakeoverMode, TakeoverEvent], TakeoverMode]] = {
    (TakeoverMode.APPROACH, TakeoverEvent.AT_APPROACH): TakeoverMode.DOCK,
    (TakeoverMode.APPROACH, TakeoverEvent.NO_ROUTE): TakeoverMode.BLOCKED,
    (TakeoverMode.BLOCKED, TakeoverEvent.ROUTE): TakeoverMode.APPROACH,
    (TakeoverMode.BLOCKED, TakeoverEvent.AT_APPROACH): TakeoverMode.DOCK,
    (TakeoverMode.DOCK, TakeoverEvent.CONTACT): TakeoverMode.DOCKED,
    (TakeoverMode.DOCK, TakeoverEvent.OFF_LINE): TakeoverMode.APPROACH,
}


def next_takeover_mode(mode: TakeoverMode, event: TakeoverEvent) -> TakeoverMode:
    """The table lookup; unlisted pairs keep ``mode`` (DOCKED is never left)."""
    return TAKEOVER_TRANSITIONS.get((mode, event), mode)


@dataclass(frozen=True, slots=True)
class TakeoverConfig:
    robot: RobotParams
    box: BoxSpec  # its size (the pose is where the box was at the start, not used)
    dock_in_box: Point  # the vacant role's place in the box frame (x along its heading)
    partner_in_box: Point | None  # the remaining pusher's place, None: no pusher remains

    @classmethod
    def for_slot(
        cls,
        slot: int,
        partner_slot: int,
        pushers: int,
        spacing_m: float,
        robot: RobotParams,
        box: BoxSpec,
    ) -> TakeoverConfig:
        """Pusher ``slot`` of ``pushers`` (k_pushers.py), docking at its station on the rear
        edge beside the pusher of ``partner_slot``; k = 2 is :meth:`for_pair`."""
        if pushers == 2:
            return cls.for_pair("left" if slot == 1 else "right", spacing_m, robot, box)
        x = -(box.depth_m / 2.0 + robot.radius_m)
        return cls(
            robot,
            box,
            Point(x_m=x, y_m=station_offset_m(slot, pushers, spacing_m)),
            Point(x_m=x, y_m=station_offset_m(partner_slot, pushers, spacing_m)),
        )  # fmt: skip

    @classmethod
    def for_pair(
        cls, side: PusherSide, spacing_m: float, robot: RobotParams, box: BoxSpec
    ) -> TakeoverConfig:
        """The paper's pair: the pushers on the rear edge, ``spacing_m`` apart, centred."""
        x = -(box.depth_m / 2.0 + robot.radius_m)
        s = side_sign(side)
        return cls(
            robot,
            box,
            Point(x_m=x, y_m=s * spacing_m / 2.0),
            Point(x_m=x, y_m=-s * spacing_m / 2.0),
        )


@dataclass(frozen=True, slots=True)
class TakeoverInputs:
    """``own`` and ``fan`` this tick's readings (None: withheld, a blind tick); ``partner`` the
    remaining pusher's newest pose (from its state), ``others`` every other robot to keep clear
    of (the watcher, spares), ``station`` the vacant role's station, ``obstacle_points`` the
    newest shared map's."""

    tick: int
    own: Pose | None
    fan: BoxSensing | None
    partner: Pose | None
    station: Pose
    obstacle_points: tuple[Point, ...] = ()
    others: tuple[Pose | Point, ...] = ()


@dataclass(frozen=True, slots=True)
class TakeoverMemory:
    mode: TakeoverMode = TakeoverMode.APPROACH
    started_tick: int | None = None
    docked_tick: int | None = None


@dataclass(frozen=True, slots=True)
class TakeoverNote:
    kind: str  # takeover_started | docked | takeover_blocked
    detail: str


@dataclass(frozen=True, slots=True)
class TakeoverOutput:
    memory: TakeoverMemory
    wheels: WheelSpeeds
    events: tuple[TakeoverNote, ...] = ()
    route: tuple[Point, ...] = ()  # the route it follows this tick (for views and tests)

    @property
    def mode(self) -> str:
        return str(self.memory.mode)


# ---------------------------------------------------------------------- where


def dock_pose(config: TakeoverConfig, station: Pose, partner: Pose | None) -> Pose:
    """Where the new pusher docks: beside the partner at the formation's place, else the
    vacant role's station."""
    if partner is None or config.partner_in_box is None:
        return station
    offset = Point(
        x_m=config.dock_in_box.x_m - config.partner_in_box.x_m,
        y_m=config.dock_in_box.y_m - config.partner_in_box.y_m,
    )
    at = to_world(partner, offset)
    return Pose(x_m=at.x_m, y_m=at.y_m, theta_rad=partner.theta_rad)


def box_estimate(config: TakeoverConfig, dock: Pose) -> Pose:
    """The box's pose if the dock pose is the vacant role's place on it."""
    centre = to_world(dock, Point(x_m=-config.dock_in_box.x_m, y_m=-config.dock_in_box.y_m))
    return Pose(x_m=centre.x_m, y_m=centre.y_m, theta_rad=dock.theta_rad)


def approach_point(dock: Pose) -> Point:
    return to_world(dock, Point(x_m=-APPROACH_BACK_M, y_m=0.0))


def obstacles(config: TakeoverConfig, dock: Pose, inputs: TakeoverInputs) -> tuple[Polygon, ...]:
    """The box's footprint, the partner and the other robots, the mapped clusters: grown."""
    radius = config.robot.radius_m
    box = config.box
    footprint = rectangle(box_estimate(config, dock), box.depth_m / 2.0, box.width_m / 2.0)
    robots = (*(() if inputs.partner is None else (inputs.partner,)), *inputs.others)
    return (
        grown(footprint, radius + BOX_MARGIN_M),
        *(disc_polygon(Point(x_m=r.x_m, y_m=r.y_m), 2 * radius + ROBOT_MARGIN_M) for r in robots),
        *cluster_polygons(inputs.obstacle_points, radius + OBSTACLE_MARGIN_M),
    )


# ---------------------------------------------------------------------- the tick


def takeover_tick(
    config: TakeoverConfig, inputs: TakeoverInputs, memory: TakeoverMemory
) -> TakeoverOutput:
    """One tick of taking a pusher role over (see the module docstring)."""
    own, fan = inputs.own, inputs.fan
    if own is None or fan is None or memory.mode is TakeoverMode.DOCKED:
        return TakeoverOutput(memory, STOPPED)
    notes: tuple[TakeoverNote, ...] = ()
    if memory.started_tick is None:
        memory = replace(memory, started_tick=inputs.tick)
        notes = (TakeoverNote("takeover_started", f"at tick {inputs.tick}"),)
    dock = dock_pose(config, inputs.station, inputs.partner)
    goal = approach_point(dock)
    route: tuple[Point, ...] = ()
    if memory.mode is not TakeoverMode.DOCK:
        route = (
            plan_route(Point(x_m=own.x_m, y_m=own.y_m), goal, obstacles(config, dock, inputs)) or ()
        )
    event = _event(config, memory.mode, own, fan, dock, goal, found=bool(route))
    mode = next_takeover_mode(memory.mode, event)
    notes = notes + _notes(memory, mode, inputs.tick)
    memory = replace(
        memory, mode=mode, docked_tick=inputs.tick if mode is TakeoverMode.DOCKED else None
    )
    if mode is TakeoverMode.APPROACH and route:
        left = distance(own, goal)
        fraction = max(min(left / SLOW_WITHIN_M, 1.0), MIN_APPROACH_FRACTION)
        return TakeoverOutput(memory, steer(own, route[0], config.robot, fraction), notes, route)
    if mode is TakeoverMode.DOCK:
        return TakeoverOutput(memory, _dock_wheels(config, own, fan, dock), notes)
    return TakeoverOutput(memory, STOPPED, notes, route)


def _event(
    config: TakeoverConfig,
    mode: TakeoverMode,
    own: Pose,
    fan: BoxSensing,
    dock: Pose,
    goal: Point,
    *,
    found: bool,
) -> TakeoverEvent:
    """The one event this tick's geometry means, for the mode table."""
    if mode is TakeoverMode.DOCK:
        if docked(fan, config.robot.radius_m):
            return TakeoverEvent.CONTACT
        line = to_local(dock, Point(x_m=own.x_m, y_m=own.y_m))
        if abs(line.y_m) > OFF_LINE_M or line.x_m < -(APPROACH_BACK_M + OFF_LINE_M):
            return TakeoverEvent.OFF_LINE
        return TakeoverEvent.NONE
    if distance(own, goal) <= APPROACH_TOLERANCE_M or _on_line(own, dock):
        return TakeoverEvent.AT_APPROACH
    return TakeoverEvent.ROUTE if found else TakeoverEvent.NO_ROUTE


def _on_line(own: Pose, dock: Pose) -> bool:
    """On the docking line behind the box and facing along it: the approach point is behind."""
    line = to_local(dock, Point(x_m=own.x_m, y_m=own.y_m))
    facing = abs(math.remainder(own.theta_rad - dock.theta_rad, 2.0 * math.pi)) < 0.35
    return abs(line.y_m) < CORRIDOR_M and -APPROACH_BACK_M <= line.x_m <= 0.0 and facing


def docked(fan: BoxSensing, radius_m: float) -> bool:
    """At the box: touching it, or the fan's face within DOCKED_GAP_M of the robot's front."""
    gap = _fan_gap_m(fan, radius_m)
    return fan.in_contact or (gap is not None and gap <= DOCKED_GAP_M)


def _fan_gap_m(fan: BoxSensing, radius_m: float) -> float | None:
    return box_gap_m(fan, radius_m) if box_seen(fan) else None


def _dock_wheels(config: TakeoverConfig, own: Pose, fan: BoxSensing, dock: Pose) -> WheelSpeeds:
    """Along the docking line, slowing with the gap to the box (the fan's, else the line's)."""
    line = to_local(dock, Point(x_m=own.x_m, y_m=own.y_m))
    carrot = to_world(dock, Point(x_m=line.x_m + DOCK_LOOKAHEAD_M, y_m=0.0))
    gap = _fan_gap_m(fan, config.robot.radius_m)
    remaining = gap if gap is not None else max(-line.x_m, 0.0)
    fraction = max(min(remaining / DOCK_SLOW_WITHIN_M, 1.0), DOCK_CREEP_FRACTION)
    return steer(own, carrot, config.robot, fraction)


def _notes(before: TakeoverMemory, mode: TakeoverMode, tick: int) -> tuple[TakeoverNote, ...]:
    if mode is TakeoverMode.DOCKED and before.mode is not TakeoverMode.DOCKED:
        started = before.started_tick if before.started_tick is not None else tick
        return (
            TakeoverNote("docked", f"at tick {tick}, {tick - started} ticks after tick {started}"),
        )
    if mode is TakeoverMode.BLOCKED and before.mode is not TakeoverMode.BLOCKED:
        return (TakeoverNote("takeover_blocked", f"no route to the vacant side at tick {tick}"),)
    return ()
