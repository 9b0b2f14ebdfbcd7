"""The scouting watcher's way round the formation (issue 12): clear of the box, the pushers and
the ground the box drives over next.

A watcher scouting the formation's corridor (scouting.py) drives to a point ahead of the box.
When it starts from behind or beside the formation — a spare that took the watcher's role over
(watcher_takeover.py) starts wherever it was — the straight way there runs through the box's
path, and Eqs. (6)–(9) with the watcher's own Eq. (12) see only mapped obstacles, never the box
or the pushers (the lidar sees obstacles only). A robot that only watches drives through the
formation (sim/world.py); a spare that became the watcher can push, so it meets the box.
Measured before this module (``two_deaths``, the new watcher behind the formation): it struck
the box's side as the formation moved off, the box slid 0.25 m along the pushers and turned
from 1.48 to 1.22 rad, and the formation never recovered (442 mm mean deviation, time
limit).

So the formation is, for a scouting watcher, two convex obstacles in the virtual robot's frame
(formation_footprint: from the pushers' backs to the box's front, its half-width):

* the **core**: that footprint grown by the watcher's radius and CORE_MARGIN_M;
* the **keep-out**: the footprint lengthened by KEEP_AHEAD_M ahead of the box (where it drives
  next: ≈ 2.5 s at the pushers' top speed) and grown by the radius and KEEP_OUT_MARGIN_M.

A scout point inside the keep-out is moved along the formation's heading to just beyond its
front (``clear_of_formation``): from there the lidar still scans it, and the watcher does not
park in the box's way. While the straight way to the scout point crosses either polygon (the
keep-out only if the watcher is not inside it already: a watcher ahead of the box, in its
path, leaves it forwards), the watcher follows the shortest route (routes.py) round both and
round the mapped obstacles near it, as a new watcher drives to its station
(watcher_takeover.py); otherwise Eqs. (6)–(9), (12) drive it as before, so nothing changes
where the formation is not in the way.

*Choice:* one rectangle for box and pushers (4 corners, not a polygon per robot as the
takeover's route has): the route is planned on every tick it is needed, and the pushers stand
inside the footprint's width anyway.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.strategy.formation import Footprint, formation_footprint
from agents.strategy.geometry import Point, Pose, distance, to_local, to_world, virtual_robot
from agents.strategy.point_index import near
from agents.strategy.routes import Polygon, cluster_polygons, crosses, inside, plan_route, rectangle
from bus_schemas.scenario import BoxSpec, RobotParams

KEEP_AHEAD_M = 1.0  # the box's path kept clear: ≈ 2.5 s at the pushers' 0.4 m/s
CORE_MARGIN_M = 0.15  # beyond the watcher's radius, round box and pushers
KEEP_OUT_MARGIN_M = 0.2  # beyond the watcher's radius, round the keep-out
BEYOND_M = 0.05  # a scout point moved out of the keep-out lands this far beyond its front
OBSTACLE_MARGIN_M = 0.25  # beyond the watcher's radius, round a mapped cluster (as a takeover)
ROUTE_REACH_M = 2.0  # mapped points this much farther than the scout point may bound the route


@dataclass(frozen=True, slots=True)
class FormationShape:
    """The formation as a scouting watcher keeps clear of it: the virtual robot, the core and
    the keep-out (world frame, counter-clockwise), and the keep-out's front (virtual frame)."""

    vir: Pose
    core: Polygon
    keep_out: Polygon
    keep_out_front_m: float
    keep_out_half_m: float
    keep_out_rear_m: float


def formation_shape(left: Pose, right: Pose, robot: RobotParams, box: BoxSpec) -> FormationShape:
    """The core and the keep-out of the formation the pushers' poses say (module docstring)."""
    vir = virtual_robot(left, right)
    fp = formation_footprint(robot, box, distance(left, right))
    core = _grown_footprint(vir, fp, 0.0, robot.radius_m + CORE_MARGIN_M)
    grow = robot.radius_m + KEEP_OUT_MARGIN_M
    keep_out = _grown_footprint(vir, fp, KEEP_AHEAD_M, grow)
    return FormationShape(
        vir,
        core,
        keep_out,
        fp.x_front_m + KEEP_AHEAD_M + grow,
        fp.half_width_m + grow,
        fp.x_rear_m - grow,
    )


def _grown_footprint(vir: Pose, fp: Footprint, ahead_m: float, grow_m: float) -> Polygon:
    """The footprint lengthened by ``ahead_m`` at the front, every side moved out by
    ``grow_m`` (a rectangle: growing it is exact)."""
    rear, front = fp.x_rear_m - grow_m, fp.x_front_m + ahead_m + grow_m
    centre = to_world(vir, Point(x_m=(rear + front) / 2.0, y_m=0.0))
    return rectangle(
        Pose(x_m=centre.x_m, y_m=centre.y_m, theta_rad=vir.theta_rad),
        (front - rear) / 2.0,
        fp.half_width_m + grow_m,
    )


def clear_of_formation(target: Point, shape: FormationShape) -> Point:
    """``target``, or, inside the keep-out, the point BEYOND_M beyond the keep-out's front on
    the formation's heading abeam it (the lidar scans it from there; module docstring)."""
    local = to_local(shape.vir, target)
    within = (
        shape.keep_out_rear_m < local.x_m < shape.keep_out_front_m
        and abs(local.y_m) < shape.keep_out_half_m
    )
    if not within:
        return target
    return to_world(shape.vir, Point(x_m=shape.keep_out_front_m + BEYOND_M, y_m=local.y_m))


def in_the_way(start: Point, target: Point, shape: FormationShape) -> bool:
    """Whether the straight way start → target runs through the core, or through the
    keep-out from outside it."""
    if not inside(start, shape.core) and crosses(start, target, shape.core):
        return True
    return not inside(start, shape.keep_out) and crosses(start, target, shape.keep_out)


def scout_waypoint(
    pose: Pose,
    target: Point,
    shape: FormationShape,
    points_by_x: tuple[Point, ...],
    robot: RobotParams,
) -> Point | None:
    """Where a scouting watcher at ``pose`` steers next on its way to ``target``:

    * ``target`` itself while the straight way is clear of the formation (``in_the_way``):
      the caller's own driving (Eqs. (6)–(9), (12)) takes it there;
    * else the next point of the shortest route round the core, the keep-out and the mapped
      clusters within reach; round the formation alone if a mapped cluster's margin holds
      the target (the obstacle layer then takes it the last metres);
    * None: no route round the formation (the caller stops rather than cut through it)."""
    start = Point(x_m=pose.x_m, y_m=pose.y_m)
    if not in_the_way(start, target, shape):
        return target
    formation = (shape.core, shape.keep_out)
    reach = distance(start, target) + ROUTE_REACH_M
    nearby = tuple(near(points_by_x, start, reach))
    clusters = cluster_polygons(nearby, robot.radius_m + OBSTACLE_MARGIN_M) if nearby else ()
    for obstacles in ((*formation, *clusters), formation):
        route = plan_route(start, target, obstacles)
        if route:
            return route[0]
        if not clusters:
            break
    return None
