"""The watcher's whole decision for one control tick: inputs in, wheels, memory and the shared
perception out.

* **blind tick** (own pose, scan, sighting or clock withheld by a fault) ⇒ stop, memory unchanged;
  it still shares what it knows (the pushers wait for its perception);
* otherwise it maps and tracks the destination (watcher_perceive), then decides its own wheels
  (Eqs. (6)–(9), (12));
* **a pusher gone** (liveliness lost) ⇒ it stops: leading the formation on alone would only lose
  it. It keeps mapping meanwhile.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.strategy.geometry import Pose
from agents.strategy.mapping import PerceptionView
from agents.strategy.watcher import (
    WatcherMemory,
    watcher_perceive,
    watcher_perception,
    watcher_step,
)
from agents.strategy.wheels import STOPPED, WheelSpeeds
from bus_schemas.messages import LidarScan, TargetSighting
from bus_schemas.scenario import RobotParams, SensorSpec, StrategyParams


@dataclass(frozen=True, slots=True)
class WatcherConfig:
    params: StrategyParams
    robot: RobotParams
    sensors: SensorSpec


@dataclass(frozen=True, slots=True)
class WatcherReadings:
    """The watcher's own readings of one tick."""

    pose: Pose
    scan: LidarScan
    sighting: TargetSighting
    dt_s: float  # the control period


@dataclass(frozen=True, slots=True)
class WatcherOutput:
    memory: WatcherMemory
    wheels: WheelSpeeds
    perception: PerceptionView  # what it shares at this tick
    mode: str  # what its state message says it is doing


def watcher_tick(
    config: WatcherConfig,
    tick: int,
    readings: WatcherReadings | None,
    pushers_gone: tuple[str, ...],
    memory: WatcherMemory,
) -> WatcherOutput:
    """The watcher's decision at ``tick``; ``readings`` None = a blind tick."""
    if readings is None:
        return WatcherOutput(memory, STOPPED, watcher_perception(memory), str(memory.mode))
    pose = readings.pose
    memory = watcher_perceive(
        memory, pose, readings.scan, readings.sighting, tick, readings.dt_s, config.params
    )
    if pushers_gone:
        wheels = STOPPED
        mode = f"hold ({', '.join(pushers_gone)} gone)"
    else:
        wheels, memory = watcher_step(memory, pose, config.params, config.robot, config.sensors)
        mode = str(memory.mode)
    return WatcherOutput(memory, wheels, watcher_perception(memory), mode)
