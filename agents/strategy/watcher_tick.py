"""The watcher's whole decision for one control tick: inputs in, wheels, memory and the shared
perception out.

* **own pose withheld** by a fault (scan, sighting and clock in): the pose it acted on at
  tick−1, carried on by the wheel speeds it commanded then (dead_reckoning.py, as a pusher
  does), stands in for at most ``dead_reckoning_ticks`` ticks in a row, and it decides its
  wheels from that as usual. *Choice:* nothing is mapped or sighted from an estimate: the
  pushers plan against the map with an allowance for the *measured* pose's noise
  (mapping.map_allowance_m), which a dead-reckoned pose's drift is not part of; one tick's scan
  is lost for the map, as it was when the watcher stopped;
* **blind tick** (scan, sighting or clock withheld, or the pose beyond dead reckoning) ⇒ stop,
  memory unchanged; it still shares what it knows (the pushers wait for its perception);
* otherwise it maps and tracks the destination (watcher_perceive), then decides its own wheels
  (Eqs. (6)–(9), (12));
* **scouting** (issue 12, scouting.py): ground nobody scanned in the formation's corridor
  ahead is its destination before the truck; its state's mode then reads ``scout_<mode>``.
  While the straight way there runs through the formation or the box's path, it follows a
  route round them instead (scout_route.py; mode ``scout_route``, or ``scout_wait`` with no
  route: it stands rather than cut through);
* **a pusher gone** (liveliness lost) ⇒ it stops: leading the formation on alone would only lose
  it. It keeps mapping meanwhile.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from agents.strategy.dead_reckoning import dead_reckoned
from agents.strategy.geometry import Point, Pose
from agents.strategy.mapping import PerceptionView
from agents.strategy.modes import WatcherMode
from agents.strategy.routes import drive_wheels
from agents.strategy.scout_route import formation_shape, scout_waypoint
from agents.strategy.scouting import FormationSeen, scout_target
from agents.strategy.watcher import (
    WatcherMemory,
    destination_now,
    watcher_perceive,
    watcher_perception,
    watcher_step,
)
from agents.strategy.wheels import STOPPED, WheelSpeeds
from bus_schemas.messages import LidarScan, TargetSighting
from bus_schemas.scenario import BoxSpec, RobotParams, SensorSpec, StrategyParams


@dataclass(frozen=True, slots=True)
class WatcherConfig:
    params: StrategyParams
    robot: RobotParams
    sensors: SensorSpec
    box: BoxSpec = field(default_factory=BoxSpec)  # the formation's corridor (scouting.py)


@dataclass(frozen=True, slots=True)
class WatcherReadings:
    """The watcher's own readings of one tick."""

    pose: Pose | None  # None: a fault withheld the own pose (dead-reckoned, see above)
    scan: LidarScan
    sighting: TargetSighting
    dt_s: float  # the control period


@dataclass(frozen=True, slots=True)
class WatcherOutput:
    memory: WatcherMemory
    wheels: WheelSpeeds
    perception: PerceptionView  # what it shares at this tick
    mode: str  # what its state message says it is doing
    pose: Pose | None = None  # the pose the decision acted on (None: it stopped blind)


def watcher_pose_estimate(
    config: WatcherConfig, memory: WatcherMemory, tick: int, dt_s: float
) -> Pose | None:
    """Its own pose at ``tick`` dead-reckoned from its decision of tick−1, or None: no decision
    at tick−1 to carry on (it stopped blind, or restarted), or already ``dead_reckoning_ticks``
    ticks in a row without a measured pose."""
    if memory.acted_pose is None or memory.acted_tick != tick - 1:
        return None
    if memory.blind_ticks >= config.params.dead_reckoning_ticks:
        return None
    return dead_reckoned(memory.acted_pose, memory.acted_wheels, config.robot, dt_s)


def watcher_tick(
    config: WatcherConfig,
    tick: int,
    readings: WatcherReadings | None,
    pushers_gone: tuple[str, ...],
    memory: WatcherMemory,
    formation: FormationSeen | None = None,
) -> WatcherOutput:
    """The watcher's decision at ``tick``; ``readings`` None = a blind tick. ``formation``:
    the pushers' poses and mode as their states of tick−1 said (None: not heard), whose
    corridor it scouts (scouting.py)."""
    if readings is None:
        return WatcherOutput(
            memory, STOPPED, watcher_perception(memory, config.params.scan_holds), str(memory.mode)
        )
    pose, blind_ticks = readings.pose, 0
    if pose is None:
        pose = watcher_pose_estimate(config, memory, tick, readings.dt_s)
        if pose is None:
            return WatcherOutput(
                memory,
                STOPPED,
                watcher_perception(memory, config.params.scan_holds),
                str(memory.mode),
            )
        blind_ticks = memory.blind_ticks + 1
        memory = replace(memory, tick=tick, dt_s=readings.dt_s)  # nothing mapped from it
    else:
        memory = watcher_perceive(
            memory, pose, readings.scan, readings.sighting, tick, readings.dt_s, config.params
        )
    if pushers_gone:
        wheels = STOPPED
        mode = f"hold ({', '.join(pushers_gone)} gone)"
    else:
        memory = replace(memory, scouting=_scouting(config, memory, formation))
        routed = _round_the_formation(config, memory, pose, formation)
        if routed is not None:
            wheels, mode = routed
            memory = replace(memory, mode=WatcherMode.FORWARD)  # a route's leg: no turn kept
        else:
            wheels, memory = watcher_step(memory, pose, config.params, config.robot, config.sensors)
            mode = str(memory.mode) if memory.scouting is None else f"scout_{memory.mode}"
    memory = replace(
        memory, acted_tick=tick, acted_pose=pose, acted_wheels=wheels, blind_ticks=blind_ticks
    )
    return WatcherOutput(
        memory, wheels, watcher_perception(memory, config.params.scan_holds), mode, pose
    )


def _scouting(
    config: WatcherConfig, memory: WatcherMemory, formation: FormationSeen | None
) -> Point | None:
    if not config.params.scan_holds:
        return None  # no holds for unscanned ground, so nothing to scout for
    return scout_target(
        formation,
        destination_now(memory),
        memory.scanned.view,
        memory.obstacle_map.points,
        (config.params, config.robot, config.box),
    )


def _round_the_formation(
    config: WatcherConfig, memory: WatcherMemory, pose: Pose, formation: FormationSeen | None
) -> tuple[WheelSpeeds, str] | None:
    """The wheels and mode of a scouting watcher whose straight way to its scout point runs
    through the formation (scout_route.py); None: the way is clear (or it is not scouting),
    Eqs. (6)–(9), (12) drive it."""
    target = memory.scouting
    if target is None or formation is None:
        return None
    shape = formation_shape(formation.left, formation.right, config.robot, config.box)
    waypoint = scout_waypoint(pose, target, shape, memory.obstacle_map.points, config.robot)
    if waypoint == target:
        return None
    if waypoint is None:
        return STOPPED, "scout_wait"
    return drive_wheels(pose, waypoint, config.robot), "scout_route"
