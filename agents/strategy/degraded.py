"""No spare left: may the pushers go on without a watcher? (issue 14, degraded behaviour)

When the watcher is lost for good and no robot can take its role, the pushers hold its last
perception — the destination (static, or carried on at its estimated velocity) and the mapped
obstacle points — and their own sensing (pose, box fan). They may push on with the last map only
while that is *safe*, bounded here by two checks on the corridor the formation sweeps next:

* **clear**: no mapped point in the rectangle ahead of the box's front edge, the box's width plus
  the η margin (Eq. (10)'s) on each side, as long as the stopping distance plus a look-ahead;
* **mapped**: that rectangle lies within the lidar's range of the watcher's last pose (its last
  renewal carries it: the vacated role's station). That disc is what the watcher saw last, so a
  point there that it did not map is free (the shipped obstacles are static); beyond it, the map
  says nothing, and the pushers stop.

and on what the last perception can still be trusted for:

* **static target**: its destination carries no velocity. A moving truck's last estimate is
  where it was, not where it will be: carried on blind, the box would be pushed at a guess;
* **not too old**: the perception is at most ``MAP_MAX_AGE_S`` old. The shipped worlds never
  move an obstacle, but a map is a snapshot; beyond this age the team no longer claims it holds.

Otherwise they stop and say why: pusher_tick turns a stop into the ``formation_stalled`` event
that the run's report keys its ``stall`` on. The verdict is a pure function; pusher_tick consults
it each tick while ``PusherInputs.no_watcher`` says the watcher role is unfilled (no holder, no
spare able to take it: agents/roles/unfilled.py, the shell's to tell) and, while it says go, lets
the last perception stand beyond the stale limit.

**Stopped for good.** A stop that has held ``FINAL_STOP_S`` without a ``go`` in between is
announced once more, as ``stopped_for_good``: by then the formation stands (the stop reaches
the wheels within ``LATENCY_TICKS``, the snapshot it is decided from lags one tick more), and
standing, nothing the verdict reads changes any more — the last perception is fixed (no
watcher sends another), the watcher's last pose is fixed, the pushers' poses stand, and the
map's age only grows, towards a stop. Only what the pushers do not decide could undo it: the
watcher role filled again (a spare or the watcher back) or the team moved from outside (a
push). :func:`team_stopped_for_good` is the team's verdict from those announcements, which the
simulator ends the run on once it also knows the watcher is lost for good.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from agents.strategy.coverage import Corridor, first_unscanned
from agents.strategy.geometry import Point, Pose, to_local, to_world, virtual_robot
from agents.strategy.mapping import PerceptionView
from bus_schemas.scenario import BoxSpec, RobotParams, StrategyParams

LOOKAHEAD_M = 0.5  # beyond the stopping distance: what the next ticks drive into
LATENCY_TICKS = 2  # a decision reaches the wheels a tick later, and they stop within one
# The oldest last map the pushers go on with. The shipped worlds are static, and paper_static's
# rest of the way after a loss at 15 s takes ~30 s: this leaves that twice over, no more.
MAP_MAX_AGE_S = 60.0
# A destination slower than this counts as static (the watcher's estimate of a parked truck
# is 0 exactly; anything it measured moving is not).
STATIC_TARGET_MPS = 1e-3
PREFIX = "no watcher, no spare"
# How long a degraded stop holds, with no ``go`` between, before it is announced as for good:
# well beyond the LATENCY_TICKS + 1 it takes the formation to stand (module docstring), short
# next to the run it ends (paper_static: 147 s to the time limit).
FINAL_STOP_S = 1.0


@dataclass(frozen=True, slots=True)
class LastWatch:
    """What the lost watcher left besides its perceptions: its last pose (its role's station,
    from its last renewal) and the range of its lidar (the scenario's)."""

    pose: Pose
    lidar_range_m: float


@dataclass(frozen=True, slots=True)
class DegradedVerdict:
    go: bool
    reason: str


def stopping_distance_m(robot: RobotParams, control_hz: int) -> float:
    """What the formation drives at top speed between deciding to stop and standing."""
    return robot.phi_max_radps * robot.wheel_radius_m * LATENCY_TICKS / control_hz


def degraded_verdict(
    perception: PerceptionView | None,
    left: Pose,
    right: Pose,
    watcher_last: Pose | None,
    lidar_range_m: float,
    box: BoxSpec,
    robot: RobotParams,
    params: StrategyParams,
    control_hz: int,
    age_ticks: int = 0,
) -> DegradedVerdict:
    """Whether the pushers may go on with the last perception (see the module docstring);
    ``age_ticks``: how old it is, in ticks of ``control_hz``."""
    if perception is None or perception.destination is None:
        return DegradedVerdict(False, f"{PREFIX}: no destination to go on to")
    if watcher_last is None:
        return DegradedVerdict(False, f"{PREFIX}: what the last map covers is unknown")
    speed = math.hypot(perception.destination_vx_mps, perception.destination_vy_mps)
    if speed > STATIC_TARGET_MPS:
        return DegradedVerdict(
            False, f"{PREFIX}: the target moves ({speed:.2f} m/s), the last map cannot follow it"
        )
    if age_ticks > MAP_MAX_AGE_S * control_hz:
        return DegradedVerdict(
            False, f"{PREFIX}: the last map is {age_ticks / control_hz:.0f} s old"
            f" (at most {MAP_MAX_AGE_S:.0f} s)"
        )  # fmt: skip
    vir = virtual_robot(left, right)
    front = robot.radius_m + box.depth_m
    length = stopping_distance_m(robot, control_hz) + LOOKAHEAD_M
    half = box.width_m / 2.0 + params.eta_margin_m
    for p in perception.obstacle_points:
        q = to_local(vir, p)
        if front <= q.x_m <= front + length and abs(q.y_m) <= half:
            return DegradedVerdict(
                False,
                f"{PREFIX}: a mapped obstacle {q.x_m - front:.2f} m ahead of the box",
            )
    if perception.coverage is not None:  # where the last map is known (coverage.py)
        ahead = Corridor(x_from_m=front, x_to_m=front + length, half_width_m=half)
        points = tuple(sorted(perception.obstacle_points))
        unknown = first_unscanned(perception.coverage, vir, ahead, points)
        if unknown is not None:  # no watcher to scout it: a stop, not a wait
            return DegradedVerdict(
                False,
                f"{PREFIX}: the way ahead at ({unknown.x_m:.1f}, {unknown.y_m:.1f}) m was"
                " never scanned (not mapped)",
            )
    corners = (
        to_world(vir, Point(x_m=x, y_m=y)) for x in (front, front + length) for y in (-half, half)
    )
    reach = max(math.hypot(c.x_m - watcher_last.x_m, c.y_m - watcher_last.y_m) for c in corners)
    if reach > lidar_range_m:
        return DegradedVerdict(
            False,
            f"{PREFIX}: the way ahead is {reach:.1f} m from the watcher's last pose,"
            f" beyond its lidar's {lidar_range_m:.1f} m (not mapped)",
        )
    return DegradedVerdict(True, f"no watcher: last map, {length:.2f} m ahead clear and mapped")


def final_stop_ticks(control_hz: int) -> int:
    """``FINAL_STOP_S`` in ticks: the degraded stops in a row that make a stop for good."""
    return max(LATENCY_TICKS + 2, round(FINAL_STOP_S * control_hz))


@dataclass(frozen=True, slots=True)
class StopSaid:
    """A pusher's newest degraded announcement: stopped for good (with why) or going on."""

    tick: int
    final: bool
    reason: str = ""
    # The progress watchdog's stall held for good (pusher_tick's ``stalled_for_good``), not a
    # degraded stop: it holds whatever the watcher does.
    stalled: bool = False


def team_stopped_for_good(
    holders: Mapping[str, str | None], said: Mapping[str, StopSaid], *, stalled: bool = False
) -> str | None:
    """Why the degraded team has stopped for good, if it has: every pusher role held, and each
    holder's newest announcement says it stopped for good (a ``go`` since takes it back).
    ``holders``: each pusher role's holder (None: nobody), ``said``: each robot's newest
    announcement. The reason is the earliest announcement's (the first role's on a tie).
    ``stalled``: only announcements of the progress watchdog's stall count (StopSaid.stalled),
    the verdict on a team stalled for good with its watcher still there."""
    finals = []
    for robot in holders.values():
        last = None if robot is None else said.get(robot)
        if last is None or not last.final or (stalled and not last.stalled):
            return None
        finals.append(last)
    if not finals:
        return None
    return min(finals, key=lambda s: s.tick).reason
