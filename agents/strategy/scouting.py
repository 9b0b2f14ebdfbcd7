"""The watcher scouts the formation's way (issue 12): ground nobody scanned in the corridor the
formation is about to drive goes before the truck.

The formation does not drive into ground nobody scanned (formation.py, "Unscanned ground"): it
holds in WAIT_SCAN. The pushers cannot see obstacles (the paper's constraint 1), so only the
watcher can make that ground known. From the pushers' poses (their states of the tick before)
it derives the formation's corridor as the formation does — Eq. (10)'s width, from the box's
front to the planning range — SCOUT_LEAD_M longer, so that it usually scans the ground before
the formation has to hold for it. While a point of that corridor (up to the first mapped point
in it) is unscanned, that point is the watcher's destination (Eqs. (6)–(9) and its own Eq. (12)
obstacle layer, unchanged): it drives towards it and scans it on the way, usually from its
lidar's range. Once the corridor is known, the truck is its destination again.

*Choice:* scout rather than wait. Waiting alone never ends when the unscanned ground is where
the watcher's own route never passes (the long wall's near side, when the watcher went round
the far end), and the formation would stop for good with the box short of the truck. Waiting is
still what the formation does meanwhile, and all it does when no watcher scouts (an older
watcher, or one that cannot reach the ground): bounded, then STALLED, saying where.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from agents.strategy.coverage import Corridor, CoverageView, corridor_end_m, first_unscanned
from agents.strategy.formation import (
    PLAN_AHEAD_M,
    formation_footprint,
    swept_radius_m,
)
from agents.strategy.geometry import Point, Pose, distance, virtual_robot
from agents.strategy.modes import Mode
from agents.strategy.scout_route import clear_of_formation, formation_shape
from agents.strategy.wheels import turn_radius_about_virtual_m
from bus_schemas.scenario import BoxSpec, RobotParams, StrategyParams

# On a detour round an obstacle the formation's way on is not the way to the truck, so the
# watcher stays ahead of it (escorts it) rather than go on to the truck: the ground round the
# obstacle's far side is what the formation will need next, and nobody else can scan it.
DETOURING = frozenset(
    {Mode.AVOID_APPROACH, Mode.AVOID_TURN_L, Mode.AVOID_TURN_R, Mode.AVOID_PASS, Mode.WAIT_SCAN}
)
ESCORT_SHORT_M = 1.0  # the escort point stays this far short of a mapped point in the way
SCOUT_LEAD_M = 1.0  # the way to the destination is scouted this much farther than needed


def formation_corridor(
    left: Pose, right: Pose, params: StrategyParams, robot: RobotParams, box: BoxSpec
) -> tuple[Pose, Corridor]:
    """The formation's virtual robot and the corridor ahead of it that the formation needs
    known (formation.scan_corridor, with the spacing measured from the poses)."""
    vir = virtual_robot(left, right)
    spacing = distance(left, right)
    fp = formation_footprint(robot, box, spacing)
    radius = turn_radius_about_virtual_m(params, robot, spacing)
    plan_ahead = swept_radius_m(radius, fp) + params.sweep_margin_m + PLAN_AHEAD_M
    half = box.width_m / 2.0 + params.eta_margin_m
    return vir, Corridor(fp.x_front_m, plan_ahead, half)


@dataclass(frozen=True, slots=True)
class FormationSeen:
    """The formation as the pushers' states of the tick before say it: the left and right
    pushers' poses and the left pusher's mode (both decide the same, agreement.py)."""

    left: Pose
    right: Pose
    mode: str
    request: Point | None = None  # the ground the formation holds for (AgentState.scout_request)


# Modes in which the formation keeps its heading for a while: the corridor ahead of it is
# scouted SCOUT_LEAD_M farther than it needs. Turning (or standing at the start, before its
# first turn) the heading is no guide to where it goes: only what it needs now is scouted.
STRAIGHT_ON = frozenset({Mode.TRACK_FORWARD, Mode.AVOID_APPROACH, Mode.AVOID_PASS, Mode.WAIT_SCAN})


def scout_target(
    formation: FormationSeen | None,
    destination: Point | None,
    coverage: CoverageView,
    points_by_x: tuple[Point, ...],
    config: tuple[StrategyParams, RobotParams, BoxSpec],
) -> Point | None:
    """Where the watcher goes instead of the truck (None: nowhere, the truck it is):

    1. the point the formation holds for (its request), while unscanned;
    2. the nearest unscanned ground (up to the first mapped point, never beyond the
       destination) of the corridor ahead of the formation's heading, SCOUT_LEAD_M longer
       than the formation needs when it goes straight on (STRAIGHT_ON), then of the corridor
       towards the destination, SCOUT_LEAD_M longer (the way Eq. (15) turns it);
    3. on a detour (DETOURING), a point ahead of the formation (escort). *Choice:* always,
       not only when the watcher is far (a leash of 8 m was tried: on the long wall the
       watcher then went on round the far end while the formation went round the near one,
       and the formation waited for it twice, 30 s, and ran out of time).

    None also with no formation heard or no destination yet (the formation stands still).
    A point in the formation's keep-out (the box, the pushers and the ground the box drives
    over next) is moved to just beyond it on the formation's heading (scout_route.py): the
    watcher scans it from there and does not park in the box's way."""
    if formation is None or destination is None:
        return None
    target = _scout_point(formation, destination, coverage, points_by_x, config)
    if target is None:
        return None
    _, robot, box = config
    return clear_of_formation(target, formation_shape(formation.left, formation.right, robot, box))


def _scout_point(
    formation: FormationSeen,
    destination: Point,
    coverage: CoverageView,
    points_by_x: tuple[Point, ...],
    config: tuple[StrategyParams, RobotParams, BoxSpec],
) -> Point | None:
    """scout_target's 1.–3., before it is moved out of the box's path."""
    if formation.request is not None and not coverage.scanned(
        formation.request.x_m, formation.request.y_m
    ):
        return formation.request
    params, robot, box = config
    vir, corridor = formation_corridor(formation.left, formation.right, params, robot, box)
    to_go = distance(vir, destination)
    bearing = math.atan2(destination.y_m - vir.y_m, destination.x_m - vir.x_m)
    toward = Pose(x_m=vir.x_m, y_m=vir.y_m, theta_rad=bearing)
    lead = SCOUT_LEAD_M if formation.mode in STRAIGHT_ON else 0.0
    for facing, extra_m in ((vir, lead), (toward, SCOUT_LEAD_M)):
        cut = _up_to(replace(corridor, x_to_m=corridor.x_to_m + extra_m), to_go)
        found = None if cut is None else first_unscanned(coverage, facing, cut, points_by_x)
        if found is not None:
            return _on_centreline(facing, found)
    if formation.mode in DETOURING:
        return _escort_point(vir, corridor, points_by_x)
    return None


def _on_centreline(facing: Pose, p: Point) -> Point:
    """The corridor's centreline point abeam ``p``: where the watcher aims to scan it (from the
    centreline it sees both edges)."""
    c, s = math.cos(facing.theta_rad), math.sin(facing.theta_rad)
    along = c * (p.x_m - facing.x_m) + s * (p.y_m - facing.y_m)
    return Point(x_m=facing.x_m + along * c, y_m=facing.y_m + along * s)


def _escort_point(vir: Pose, corridor: Corridor, points_by_x: tuple[Point, ...]) -> Point:
    """Ahead of a formation on a detour, where it will need the ground known next: at the
    far end of its corridor, or short of the first mapped point in it."""
    end = corridor_end_m(points_by_x, vir, corridor) - ESCORT_SHORT_M
    reach = max(end, corridor.x_from_m)
    return Point(
        x_m=vir.x_m + reach * math.cos(vir.theta_rad), y_m=vir.y_m + reach * math.sin(vir.theta_rad)
    )


def _up_to(corridor: Corridor, x_m: float) -> Corridor | None:
    """The corridor cut at ``x_m`` (the destination), None if nothing of it is left."""
    if x_m <= corridor.x_from_m:
        return None
    return replace(corridor, x_to_m=min(corridor.x_to_m, x_m))
