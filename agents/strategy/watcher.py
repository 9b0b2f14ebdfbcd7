"""The watcher: destination tracking, Eqs. (6)–(9), and its own obstacle decision, Eq. (12).

Tracking (the paper): heading adjustment with the wheel on the turning side at 0 while
|y_1,D| ≥ δ_P or x_1,D < −δ_P (Eq. (6)); Forward with equal wheels once |y_1,D| < δ_P and
x_1,D ≥ δ_P (Eqs. (7), (8)); arrived when within δ_P (Eq. (9)).

*Choices:*

* The watcher stops ``watcher_standoff_m`` short of the destination (Eq. (9) with a larger
  radius): it never touches the box, but parked on the truck's centre it would sit where the
  box is headed, and the paper's termination is the box's arrival, not the watcher's.
* Band: a pivot turns r·φ̇_MAX/d·Δt (0.067 rad) per tick, which at 15 m moves the destination
  1 m sideways, far more than ±δ_P: the watcher would flip left/right for ever. The band is
  widened to max(δ_P, 0.6·ω·Δt·dist) (notes/strategy.md §7), so that one tick's turn always
  lands inside it.
* Destination behind (x < −δ_P, |y| small): turn towards the side of y, keeping the current
  turn's side so it cannot flip halfway.
* Eq. (12) as printed decides from the *pushers'* η and slopes; the DESIGN lets the watcher
  subscribe to its own pose and sensors only. So the watcher applies the same rule in its own
  frame, as if its own two wheels were q2 and q3: Forward if every mapped point ahead (within
  the look-ahead) has dist·|sin φ_1,o| = |y| ≥ its radius + a clearance, else turn away from the
  nearest such point by Eq. (11)'s slopes (TurnR if it is left of centre). While the direct way
  to the destination is blocked it keeps Forward along the obstacle (``avoid_forward``) instead
  of turning back into it, and it never pivots where its swept disc (radius d/2 + r about the
  stopped wheel) would touch a point. It collides with obstacles only, so this is its only
  collision avoidance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from agents.strategy.coverage import ScannedArea, empty_area, update_area
from agents.strategy.formation import eq11_turn
from agents.strategy.geometry import Point, Pose, distance, to_local
from agents.strategy.mapping import (
    DestinationEstimate,
    ObstacleMap,
    PerceptionView,
    empty_map,
    map_points,
    predict_destination,
    sighting_to_world,
    update_destination,
    update_map,
)
from agents.strategy.modes import WATCHER_TRANSITIONS, WatcherEvent, WatcherMode
from agents.strategy.point_index import near
from agents.strategy.wheels import STOPPED, Turn, WheelSpeeds
from bus_schemas.messages import LidarScan, TargetSighting
from bus_schemas.scenario import RobotParams, SensorSpec, StrategyParams

WATCHER_CLEARANCE_M = 0.2  # beyond its radius, to any mapped point in its path
WATCHER_LOOKAHEAD_M = 1.0  # Eq. (12) looks this far ahead
WATCHER_PIVOT_MARGIN_M = 0.05  # beyond the pivot's swept disc
WATCHER_BAND_FACTOR = 0.6  # band widening, see the module docstring
ARRIVED_HYSTERESIS_M = 0.2  # leave ARRIVED only when the destination is this much farther
DEFAULT_DT_S = 0.05  # until the first perceive call says otherwise
EMPTY_AREA = empty_area()


@dataclass(frozen=True, slots=True)
class WatcherMemory:
    obstacle_map: ObstacleMap
    mode: WatcherMode
    destination: DestinationEstimate | None
    tick: int  # tick of the last perceive call, −1 before the first
    dt_s: float  # control period, as given to watcher_perceive
    # The pose its last decision acted on (measured or dead-reckoned) and that decision's tick
    # (−1: none yet), the wheels it commanded then, and how many ticks in a row up to it had
    # no measured pose (watcher_tick.py: a withheld own pose is dead-reckoned, bounded).
    acted_tick: int = -1
    acted_pose: Pose | None = None
    acted_wheels: WheelSpeeds = STOPPED
    blind_ticks: int = 0
    # The ground its lidar has covered (coverage.py), shared with the map; and the unscanned
    # point of the formation's corridor it is scouting (scouting.py), None while it is not.
    scanned: ScannedArea = EMPTY_AREA
    scouting: Point | None = None


def initial_watcher_memory(params: StrategyParams) -> WatcherMemory:
    return WatcherMemory(
        empty_map(params.map_resolution_m), WatcherMode.SEARCH, None, -1, DEFAULT_DT_S
    )


def watcher_perceive(
    memory: WatcherMemory,
    pose: Pose,
    scan: LidarScan,
    sighting: TargetSighting,
    tick: int,
    dt_s: float,
    params: StrategyParams,
) -> WatcherMemory:
    """Map update from the scan, destination update from the sighting (if visible)."""
    # The map resolution is fixed at initial_watcher_memory; the scanned area is kept only
    # where the formation holds for unscanned ground (StrategyParams.scan_holds).
    destination = memory.destination
    if sighting.visible:
        destination = update_destination(destination, sighting_to_world(pose, sighting), tick, dt_s)
    return replace(
        memory,
        obstacle_map=update_map(memory.obstacle_map, pose, scan),
        scanned=update_area(memory.scanned, pose, scan) if params.scan_holds else memory.scanned,
        destination=destination,
        tick=tick,
        dt_s=dt_s,
    )


def destination_now(memory: WatcherMemory) -> Point | None:
    """The destination estimate carried to the last perceive tick (it may be unseen now)."""
    if memory.destination is None:
        return None
    return predict_destination(memory.destination, memory.tick, memory.dt_s)


def watcher_perception(memory: WatcherMemory, coverage: bool = True) -> PerceptionView:
    """What the watcher shares; ``coverage``: with where its lidar has scanned (None: not
    said, so the pushers hold for no unscanned ground)."""
    estimate = memory.destination
    return PerceptionView(
        destination_now(memory),
        estimate.vx_mps if estimate else 0.0,
        estimate.vy_mps if estimate else 0.0,
        map_points(memory.obstacle_map),
        memory.scanned.view if coverage else None,
    )


# ---------------------------------------------------------------------- the equations


def eq06_adjust_heading(x_m: float, y_m: float, delta_p_m: float) -> bool:
    """Eq. (6): |y_1,D| ≥ δ_P or x_1,D < −δ_P."""
    return abs(y_m) >= delta_p_m or x_m < -delta_p_m


def eq08_forward(x_m: float, y_m: float, delta_p_m: float) -> bool:
    """Eqs. (7)/(8): |y_1,D| < δ_P and x_1,D ≥ δ_P."""
    return abs(y_m) < delta_p_m and x_m >= delta_p_m


def eq09_arrived(x_m: float, y_m: float, delta_p_m: float) -> bool:
    """Eq. (9): √(x² + y²) < δ_P and |y| < δ_P."""
    return math.hypot(x_m, y_m) < delta_p_m and abs(y_m) < delta_p_m


def heading_adjust_wheels(turn: Turn, phi_max_radps: float) -> WheelSpeeds:
    """Heading adjustment: the wheel on the turning side at 0, the other at φ̇_MAX."""
    return WheelSpeeds(0.0, phi_max_radps) if turn is Turn.LEFT else WheelSpeeds(phi_max_radps, 0.0)


def eq12_watcher(
    points_local: tuple[Point, ...], clearance_m: float, lookahead_m: float, axle_m: float
) -> Turn | None:
    """Eq. (12) in the watcher's own frame: None (Forward) if no point ahead within the
    look-ahead has |y| < clearance; otherwise Eq. (11) with the watcher's wheels as q2/q3,
    applied to the nearest such point."""
    blocking = [p for p in points_local if 0.0 < p.x_m < lookahead_m and abs(p.y_m) < clearance_m]
    if not blocking:
        return None
    nearest = min(blocking, key=lambda p: (math.hypot(p.x_m, p.y_m), p.x_m, p.y_m))
    return eq11_turn(nearest, Point(x_m=0.0, y_m=axle_m / 2.0), Point(x_m=0.0, y_m=-axle_m / 2.0))


def _corridor_blocked(
    points_local: tuple[Point, ...], bearing_rad: float, length_m: float, clearance_m: float
) -> bool:
    c, s = math.cos(bearing_rad), math.sin(bearing_rad)
    for p in points_local:
        x = c * p.x_m + s * p.y_m
        y = -s * p.x_m + c * p.y_m
        if 0.0 < x < length_m and abs(y) < clearance_m:
            return True
    return False


def _pivot_clear(points_local: tuple[Point, ...], turn: Turn, robot: RobotParams) -> bool:
    wheel = Point(x_m=0.0, y_m=int(turn) * robot.axle_m / 2.0)
    reach = robot.axle_m / 2.0 + robot.radius_m + WATCHER_PIVOT_MARGIN_M
    return all(distance(p, wheel) > reach for p in points_local)


def _event(
    memory: WatcherMemory,
    pose: Pose,
    params: StrategyParams,
    robot: RobotParams,
    sensors: SensorSpec,
) -> WatcherEvent:
    scouting = memory.scouting is not None
    destination = memory.scouting if scouting else destination_now(memory)
    if destination is None:
        # *Choice:* never seen (in paper_dynamic the obstacle hides the truck from the start
        # posture): drive forward, avoiding obstacles, until the truck comes into view, rather
        # than wait for it to drive out from behind the obstacle.
        event = _obstacle_layer(memory, pose, None, WATCHER_LOOKAHEAD_M, robot, sensors)
        return WatcherEvent.NO_DESTINATION if event is WatcherEvent.DEST_AHEAD else event
    local = to_local(pose, destination)
    x, y = local.x_m, local.y_m
    dist = math.hypot(x, y)
    # Scouting (scouting.py), it drives towards the unscanned point until it has scanned it.
    standoff = params.delta_p_m if scouting else max(params.watcher_standoff_m, params.delta_p_m)
    if memory.mode is WatcherMode.ARRIVED and not scouting:
        standoff += ARRIVED_HYSTERESIS_M
    if dist <= standoff:
        return WatcherEvent.AT_DESTINATION

    omega = robot.wheel_radius_m * robot.phi_max_radps / robot.axle_m
    band = max(params.delta_p_m, WATCHER_BAND_FACTOR * omega * memory.dt_s * dist)
    want: Turn | None
    if eq06_adjust_heading(x, y, band):
        if abs(y) < band:  # destination behind: keep the side once chosen
            if memory.mode is WatcherMode.TURN_R:
                want = Turn.RIGHT
            elif memory.mode is WatcherMode.TURN_L:
                want = Turn.LEFT
            else:
                want = Turn.LEFT if y >= 0.0 else Turn.RIGHT
        else:
            want = Turn.LEFT if y > 0.0 else Turn.RIGHT
    elif eq08_forward(x, y, band):
        want = None
    else:
        return WatcherEvent.AT_DESTINATION  # within δ_P ahead: Eq. (9)
    return _obstacle_layer(
        memory, pose, (want, math.atan2(y, x)), min(WATCHER_LOOKAHEAD_M, dist), robot, sensors
    )


def _near_points(obstacle_map: ObstacleMap, pose: Pose, reach_m: float) -> tuple[Point, ...]:
    """The map points within ``reach_m`` along both axes of the watcher frame, in that frame,
    in map order.

    Such a point is at most reach·√2 from the watcher: only the map points near() finds
    within that distance (a superset, from the x-sorted map) are transformed, by to_local, so
    the result is exactly that of transforming every point.
    """
    candidates = near(obstacle_map.points, pose, reach_m * math.sqrt(2.0))
    local = (to_local(pose, p) for p in candidates)
    return tuple(q for q in local if abs(q.x_m) <= reach_m and abs(q.y_m) <= reach_m)


def _obstacle_layer(
    memory: WatcherMemory,
    pose: Pose,
    want: tuple[Turn | None, float] | None,
    lookahead: float,
    robot: RobotParams,
    sensors: SensorSpec,
) -> WatcherEvent:
    """Eq. (12) over what tracking wants: ``want`` is (turn or None for ahead, bearing of the
    destination), or None for plain forward."""
    reach = min(WATCHER_LOOKAHEAD_M, sensors.lidar_range_m) + robot.radius_m
    near = _near_points(memory.obstacle_map, pose, reach)
    clearance = robot.radius_m + WATCHER_CLEARANCE_M
    blocked = eq12_watcher(near, clearance, lookahead, robot.axle_m)
    turn = want[0] if want is not None else None
    if (
        want is not None
        and turn is not None
        and not _corridor_blocked(near, want[1], lookahead, clearance)
        and _pivot_clear(near, turn, robot)
    ):
        return WatcherEvent.DEST_LEFT if turn is Turn.LEFT else WatcherEvent.DEST_RIGHT
    if blocked is None:
        # Straight ahead is free: go (Eq. (8)), or follow the obstacle while the way to the
        # destination is blocked.
        return WatcherEvent.DEST_AHEAD if turn is None else WatcherEvent.DETOUR
    if memory.mode is WatcherMode.AVOID_TURN_L:
        blocked = Turn.LEFT  # keep the side once chosen: no left/right flapping at a face
    elif memory.mode is WatcherMode.AVOID_TURN_R:
        blocked = Turn.RIGHT
    if not _pivot_clear(near, blocked, robot):
        other = Turn(-int(blocked))
        if _pivot_clear(near, other, robot):
            blocked = other
    return WatcherEvent.BLOCKED_TURN_L if blocked is Turn.LEFT else WatcherEvent.BLOCKED_TURN_R


def _wheels(mode: WatcherMode, phi_max_radps: float) -> WheelSpeeds:
    if mode in (WatcherMode.FORWARD, WatcherMode.AVOID_FORWARD, WatcherMode.SEARCH):
        return WheelSpeeds(phi_max_radps, phi_max_radps)
    if mode in (WatcherMode.TURN_L, WatcherMode.AVOID_TURN_L):
        return heading_adjust_wheels(Turn.LEFT, phi_max_radps)
    if mode in (WatcherMode.TURN_R, WatcherMode.AVOID_TURN_R):
        return heading_adjust_wheels(Turn.RIGHT, phi_max_radps)
    return STOPPED


def watcher_step(
    memory: WatcherMemory,
    pose: Pose,
    params: StrategyParams,
    robot: RobotParams,
    sensors: SensorSpec,
) -> tuple[WheelSpeeds, WatcherMemory]:
    """The watcher's wheels and its next mode (Eqs. (6)–(9), (12))."""
    mode = WATCHER_TRANSITIONS[_event(memory, pose, params, robot, sensors)]
    return _wheels(mode, robot.phi_max_radps), replace(memory, mode=mode)
