"""What a scenario must satisfy beyond each field's own bounds: the checks that relate fields.

msgspec checks every field on decode (type, bounds); these look at the world as a whole and
yield each problem as one line naming the field path and what was expected, in the order a
user should fix them (a malformed obstacle before where it stands). ``scenario.load`` reports
the first, prefixed with the file.

* **Rates**: the physics rate is a multiple of the control rate, and fine enough that a robot at
  its top speed moves at most half its radius per physics step (pymunk has no continuous
  collision detection: a faster robot passes through a thin obstacle or another robot).
* **Hardware**: the axle (the distance between the drive wheels) is at most the robot's
  diameter.
* **Team** (``[[robots]]``): ids unique and none a process's own name (``sim``, ``launcher``,
  ``view``, ``recorder``); capabilities listed once each; an initial role that is one of the
  team's (watcher, pusher_1 … pusher_k with k = ``roles.pushers``, or spare), that the robot's
  capabilities allow, and held by one robot only. The table form (``[robots.watcher]`` …)
  is the three fixed robots and always passes.
* **Obstacles**: a rectangle with both sides > 0, or a convex polygon of at least 3 vertices.
  Obstacles may overlap each other: a wall or an L-shaped obstacle is built from pieces (pymunk
  takes only convex polygons), and static shapes do not collide with each other.
* **Placement at the start**: robots are circles of ``robot.radius_m``, the box, the truck and
  obstacles are polygons. No robot overlaps another robot, the box, the truck or an obstacle;
  the box overlaps neither the truck nor an obstacle; no obstacle overlaps the truck. Touching
  is allowed (the pushers start touching the box's rear edge): an overlap is deeper than
  ``TOUCH_TOLERANCE_M``. The truck is intangible in the physics, but a box or robot starting
  on it is not a transport, and an obstacle on it makes the goal unreachable.
* **Goal**: the box's centre starts further than ``sim.goal_distance_m`` from the truck's
  centre; otherwise the run is "delivered" at 0 s.
* **Floor regions**: a rectangle, a disc or a convex polygon (exactly one), that sets
  ``ground_mu`` or ``traction_mu`` (or both: a region that sets neither is a slip), and lies
  inside the coordinates' ±100 km.
* **Disturbances**: every drawn range is ``[low, high]`` with low ≤ high; the centre of mass
  stays inside the middle half of the box (``|com_x_m| ≤ depth/4``, ``|com_y_m| ≤ width/4``)
  so that every friction support point still carries weight; a push is an impulse or a force
  with a duration (exactly one), acts at a point on the box, begins before ``sim.max_time_s``
  and changes the lightest box's speed by at most ``MAX_PUSH_DELTA_V_MPS`` (beyond, it is a
  collision, and pymunk has no continuous collision detection).

* **Staffed**: a ``[[robots]]`` team holds watcher and pusher_1 … pusher_k at the start
  (k = ``$.roles.pushers``, from the box's left to its right); any number of spares and any
  robot ids may join them (a spare waits, wheels at 0). A team of k > 2 pushers
  (agents/strategy/k_pushers.py) turns about one common centre (Eq. (13) as printed is for a
  pair) and does not re-centre. The last check, so that every other problem of a team is
  reported first.

* **Several teams** (``[[teams]]``): no top-level box, truck, robots or roles (each team has
  its own); team names unique (each is a key prefix); robot ids unique across the world (each
  names a body of the one world and a process); at most MAX_ROBOTS robots in all; each team
  passes the team, placement, goal and staffing checks as a one-team world of its own (its
  problems named under ``$.teams[i]``); no robot on another team's robot or box, no box on
  another box at the start; no floor regions or disturbances (built for one team's box and
  robots). A one-team file
  without ``[[teams]]`` needs its truck and robots.

The truck's later path (a moving truck) is not checked: it is intangible and crosses nothing.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from itertools import pairwise
from typing import TYPE_CHECKING, NamedTuple

from bus_schemas.keys import LAUNCHER, SIMULATOR, VIEW
from bus_schemas.overlap import (
    Point,
    circle_polygon_depth,
    circles_depth,
    polygons_depth,
)
from bus_schemas.roles import SPARE, needed_capability, pusher_index, team_roles

if TYPE_CHECKING:
    from bus_schemas.scenario import FloorRegion, ObstacleSpec, Push, RobotSpec, Scenario

# Process names that are not robots: a robot's id is its process's name (alive/<id>, events/<id>).
RESERVED_IDS = (SIMULATOR, LAUNCHER, VIEW, "recorder")

# Shapes may touch: floating-point arithmetic on the start poses (the pushers at x = -0.55 with
# radius 0.15 against the box's rear edge at -0.4) leaves overlaps of ~1e-16 m.
TOUCH_TOLERANCE_M = 1e-6
# A robot at its top speed moves at most this fraction of its radius per physics step.
MAX_STEP_PER_RADIUS = 0.5
# A push changes the box's speed by at most this (m/s): a shove, not a crash.
MAX_PUSH_DELTA_V_MPS = 5.0
COORDINATE_MAX_M = 1.0e5  # as scenario.Coordinate


def first_problem(scenario: Scenario) -> str | None:
    """The first problem of :func:`problems`, or None when the scenario is sound."""
    return next(problems(scenario), None)


def problems(scenario: Scenario) -> Iterator[str]:
    form = list(_form(scenario))
    if form:  # every check below reads the box, truck and robots the form says are there
        yield from form
        return
    if scenario.teams:
        yield from _rates(scenario)
        yield from _hardware(scenario)
        yield from _obstacle_shapes(scenario.obstacles)
        yield from _floor(scenario)
        yield from teams_problems(scenario)
        return
    yield from _rates(scenario)
    yield from _hardware(scenario)
    yield from _team(scenario)
    yield from _obstacle_shapes(scenario.obstacles)
    yield from _placement(scenario)
    yield from _goal(scenario)
    yield from _floor(scenario)
    yield from _disturbances(scenario)
    yield from _staffed(scenario)


# ---------------------------------------------------------------------- the form

ONE_TEAM_TABLES = ("box", "truck", "robots")


def _form(scenario: Scenario) -> Iterator[str]:
    """One team at the top level (``[truck]``, ``[[robots]]`` …) or ``[[teams]]``, not both."""
    from bus_schemas.scenario import RolesSpec  # the scenario module imports this one

    written = {
        "box": scenario.box_as_written,
        "truck": scenario.truck_as_written,
        "robots": scenario.robots_as_written,
    }
    if scenario.teams:
        for table in ONE_TEAM_TABLES:
            if written[table] is not None:
                yield (
                    f"`$.{table}` is given with `$.teams`: expected each team's {table} in "
                    f"the team (`$.teams[i].{table}`), none at the top level"
                )
        if scenario.roles != RolesSpec():
            yield (
                "`$.roles` is given with `$.teams`: expected each team's roles in the team "
                "(`$.teams[i].roles`)"
            )
        return
    for table in ("truck", "robots"):
        if written[table] is None:
            yield (
                f"`$.{table}` is missing: expected a `{table}` table (or `[[teams]]`, each "
                f"team with its own)"
            )


# ---------------------------------------------------------------------- rates and hardware


def _rates(scenario: Scenario) -> Iterator[str]:
    sim, robot = scenario.sim, scenario.robot
    if sim.physics_hz % sim.control_hz:
        yield (
            f"`$.sim.physics_hz` ({sim.physics_hz}) must be a multiple of "
            f"`$.sim.control_hz` ({sim.control_hz})"
        )
    # Wheel noise can make a wheel run faster over the ground than commanded (WheelNoise).
    top_speed = robot.wheel_radius_m * robot.phi_max_radps * scenario.disturbances.wheels.max_factor
    needed_hz = top_speed / (MAX_STEP_PER_RADIUS * robot.radius_m)
    if sim.physics_hz < needed_hz:
        yield (
            f"`$.sim.physics_hz` ({sim.physics_hz}) is too coarse for the robots' top speed "
            f"({top_speed:.3g} m/s = `$.robot.wheel_radius_m` × `$.robot.phi_max_radps`"
            f"{_noise_factor(scenario)}): "
            f"expected at least {math.ceil(needed_hz)} Hz, so that a robot moves at most half "
            f"its radius ({robot.radius_m:g} m) per physics step"
        )


def _hardware(scenario: Scenario) -> Iterator[str]:
    robot = scenario.robot
    if robot.axle_m > 2.0 * robot.radius_m:
        yield (
            f"`$.robot.axle_m` ({robot.axle_m:g}) must be at most the robot's diameter, "
            f"2 × `$.robot.radius_m` = {2.0 * robot.radius_m:g} m: the wheels are on the robot"
        )


# ---------------------------------------------------------------------- the team


def robot_paths(scenario: Scenario) -> list[str]:
    """Where each robot of ``scenario.team`` is in the file: ``$.robots.pusher_l`` in the table
    form, ``$.robots[1]`` in a ``[[robots]]`` list."""
    if _is_table_form(scenario):
        return [f"$.robots.{robot.id}" for robot in scenario.team]
    return [f"$.robots[{i}]" for i in range(len(scenario.team))]


def _is_table_form(scenario: Scenario) -> bool:
    return not isinstance(scenario.robots_as_written, list)


def _team(scenario: Scenario) -> Iterator[str]:
    if _is_table_form(scenario):
        return
    roles = team_roles(scenario.roles.pushers)
    first_with_id: dict[str, str] = {}
    first_with_role: dict[str, str] = {}
    for robot, at in zip(scenario.team, robot_paths(scenario), strict=True):
        if robot.id in RESERVED_IDS:
            yield (
                f"`{at}.id` ({robot.id!r}) is a process's own name: expected a robot id other "
                f"than {', '.join(RESERVED_IDS)}"
            )
        elif robot.id in first_with_id:
            yield (
                f"`{at}.id` ({robot.id!r}) is also `{first_with_id[robot.id]}.id`: expected "
                f"every robot's id to be unique"
            )
        first_with_id.setdefault(robot.id, at)
        if len(set(robot.capabilities)) != len(robot.capabilities):
            yield f"`{at}.capabilities` lists a capability twice: expected each once"
        yield from _initial_role(robot, at, roles, scenario.roles.pushers, first_with_role)


def _initial_role(
    robot: RobotSpec, at: str, roles: tuple[str, ...], pushers: int, first: dict[str, str]
) -> Iterator[str]:
    if robot.role == SPARE:
        return
    if robot.role not in roles:
        index = pusher_index(robot.role)
        yield (
            f"`{at}.role` ({robot.role!r}) is not a role of this team"
            + (f" (pusher {index} of `$.roles.pushers` = {pushers})" if index else "")
            + f": expected one of {', '.join(roles)} or spare"
        )
        return
    needed = needed_capability(robot.role)
    if needed not in robot.capabilities:
        yield (
            f"`{at}.role` ({robot.role!r}) needs the capability {needed!r}, which "
            f"`{at}.capabilities` ({', '.join(robot.capabilities)}) lacks"
        )
    if robot.role in first:
        yield (
            f"`{at}.role` ({robot.role!r}) is also `{first[robot.role]}.role`: expected each "
            f"role held by one robot at the start (the others: spare)"
        )
    first.setdefault(robot.role, at)


def _staffed(scenario: Scenario) -> Iterator[str]:
    if _is_table_form(scenario):
        return
    pushers = scenario.roles.pushers
    held = {robot.role for robot in scenario.team}
    vacant = [role for role in team_roles(pushers) if role not in held]
    if vacant:
        yield (
            f"`$.robots`: no robot holds {', '.join(vacant)} at the start: expected every role "
            "of the team held at the start (the others: spare) until the role auction is wired "
            "into the agents (issue 14)"
        )
    if pushers > 2:
        yield from _k_pushers(scenario)


def _k_pushers(scenario: Scenario) -> Iterator[str]:
    """What a team of k > 2 pushers does not do (agents/strategy/k_pushers.py): Eq. (13) as
    printed (defined for a pair) and re-centring (the inner pushers' fans see no edge)."""
    k = scenario.roles.pushers
    if scenario.strategy.turn_model == "paper_eq13":
        yield (
            f"`$.strategy.turn_model` ('paper_eq13') with `$.roles.pushers` = {k}: Eq. (13) as "
            "printed is defined for two pushers: expected 'common_centre' or 'rigid_pivot'"
        )
    if scenario.strategy.recentre:
        yield (
            f"`$.strategy.recentre` (true) with `$.roles.pushers` = {k}: the pushers between "
            "the outer two do not re-centre: expected false"
        )
    yield from _pushers_in_order(scenario)


def _pushers_in_order(scenario: Scenario) -> Iterator[str]:
    """Pusher i of k is numbered from the box's left (+y in its frame) to its right: the
    strategy places each at its slot's station on the line of the outer two."""
    box = scenario.box
    cos_t, sin_t = math.cos(box.theta_rad), math.sin(box.theta_rad)
    lateral: list[tuple[int, float, str]] = []
    for robot in scenario.team:
        index = pusher_index(robot.role)
        if index is not None:
            y_box = -sin_t * (robot.x_m - box.x_m) + cos_t * (robot.y_m - box.y_m)
            lateral.append((index, y_box, robot.id))
    lateral.sort()
    for (i, y_i, id_i), (j, y_j, id_j) in pairwise(lateral):
        if y_j >= y_i:
            yield (
                f"`$.robots`: {id_j} (pusher_{j}) is not right of {id_i} (pusher_{i}) across the "
                f"box ({y_j:.2f} m against {y_i:.2f} m): expected pusher_1 … pusher_k from the "
                "box's left (+y) to its right"
            )


# ---------------------------------------------------------------------- obstacles


def _obstacle_shapes(obstacles: Sequence[ObstacleSpec]) -> Iterator[str]:
    for i, obstacle in enumerate(obstacles):
        has_rect = obstacle.width_m > 0 and obstacle.height_m > 0
        has_poly = len(obstacle.vertices) >= 3
        if has_rect == has_poly:
            yield (
                f"`$.obstacles[{i}]` needs either width_m and height_m > 0 "
                f"or at least 3 vertices (not both)"
            )
        elif has_poly and not is_convex_polygon(obstacle.vertices):
            yield (
                f"`$.obstacles[{i}].vertices` must list a convex polygon with non-zero "
                f"area, vertex after vertex around it"
            )


def is_convex_polygon(vertices: Sequence[tuple[float, float]]) -> bool:
    """Every turn the same way round (straight runs allowed), once round, non-zero area.

    The simulator would silently replace anything else by its convex hull.
    """
    n = len(vertices)
    turns: list[float] = []
    twice_area = 0.0
    for k in range(n):
        (ax, ay), (bx, by), (cx, cy) = vertices[k], vertices[(k + 1) % n], vertices[(k + 2) % n]
        e1, e2 = (bx - ax, by - ay), (cx - bx, cy - by)
        if e1 == (0.0, 0.0):
            return False  # a repeated vertex
        turns.append(math.atan2(e1[0] * e2[1] - e1[1] * e2[0], e1[0] * e2[0] + e1[1] * e2[1]))
        twice_area += ax * by - bx * ay
    same_way = all(t >= 0.0 for t in turns) or all(t <= 0.0 for t in turns)
    once_round = abs(abs(sum(turns)) - 2.0 * math.pi) < 1e-6
    return same_way and once_round and abs(twice_area) > 1e-9


# ---------------------------------------------------------------------- placement


class Body(NamedTuple):
    """A shape of the world at the start: a circle (``radius_m`` > 0) or a polygon."""

    path: str  # where it is in the file, e.g. "$.robots.pusher_l"
    centre: Point
    radius_m: float = 0.0
    polygon: Sequence[Point] = ()


def depth(a: Body, b: Body) -> float:
    """How deep ``a`` and ``b`` overlap (> 0), touch (0) or are apart (< 0): see overlap.py."""
    if a.radius_m > 0.0 and b.radius_m > 0.0:
        return circles_depth(a.centre, a.radius_m, b.centre, b.radius_m)
    if a.radius_m > 0.0:
        return circle_polygon_depth(a.centre, a.radius_m, b.polygon)
    if b.radius_m > 0.0:
        return circle_polygon_depth(b.centre, b.radius_m, a.polygon)
    return polygons_depth(a.polygon, b.polygon)


def _robots(scenario: Scenario) -> list[Body]:
    radius = scenario.robot.radius_m
    return [
        Body(at, (robot.x_m, robot.y_m), radius)
        for robot, at in zip(scenario.team, robot_paths(scenario), strict=True)
    ]


def _placement(scenario: Scenario) -> Iterator[str]:
    robots = _robots(scenario)
    box = Body("$.box", (scenario.box.x_m, scenario.box.y_m), polygon=scenario.box.corners())
    truck = scenario.truck
    on_truck = Body("$.truck", (truck.x_m, truck.y_m), polygon=truck.corners())
    obstacles = [
        Body(f"$.obstacles[{i}]", (spec.x_m, spec.y_m), polygon=spec.polygon())
        for i, spec in enumerate(scenario.obstacles)
    ]
    apart = f"robots are circles of radius `$.robot.radius_m` = {scenario.robot.radius_m:g} m"
    rules: list[tuple[Sequence[Body], Sequence[Body], str]] = [
        (robots, robots, f"the robots to start apart ({apart})"),
        (robots, [box], f"the robots to start outside the box ({apart}; touching is fine)"),
        ([box, *robots], [on_truck], "nothing to start on the truck"),
        ([box, *robots], obstacles, "the start to be clear of every obstacle"),
        (obstacles, [on_truck], "the truck to be clear of obstacles, or the box cannot reach it"),
    ]
    for group_a, group_b, expected in rules:
        for a, b in _pairs(group_a, group_b):
            overlap = depth(a, b)
            if overlap > TOUCH_TOLERANCE_M:
                yield f"`{a.path}` overlaps `{b.path}` by {overlap:.3g} m: expected {expected}"


def _pairs(a: Sequence[Body], b: Sequence[Body]) -> Iterator[tuple[Body, Body]]:
    """Every pair of a body of ``a`` and one of ``b``; each unordered pair once if a is b."""
    for i, first in enumerate(a):
        for second in b[i + 1 :] if a is b else b:
            yield first, second


def _goal(scenario: Scenario) -> Iterator[str]:
    box, truck, goal = scenario.box, scenario.truck, scenario.sim.goal_distance_m
    distance = math.hypot(truck.x_m - box.x_m, truck.y_m - box.y_m)
    if distance <= goal:
        yield (
            f"`$.box` starts {distance:.3g} m from the truck's centre, within "
            f"`$.sim.goal_distance_m` ({goal:g} m): expected it to start outside the goal "
            f"radius (the run would end delivered at 0 s)"
        )


def _noise_factor(scenario: Scenario) -> str:
    factor = scenario.disturbances.wheels.max_factor
    return "" if factor == 1.0 else f" × {factor:.3g} (`$.disturbances.wheels` at 3σ)"


# ---------------------------------------------------------------------- floor regions


def _floor(scenario: Scenario) -> Iterator[str]:
    for i, region in enumerate(scenario.floor):
        at = f"$.floor[{i}]"
        shapes = [
            name
            for name, given in (
                (
                    "a rectangle (width_m and height_m > 0)",
                    region.width_m > 0 and region.height_m > 0,
                ),
                ("a disc (radius_m > 0)", region.radius_m > 0),
                ("a polygon (3 or more vertices)", len(region.vertices) >= 3),
            )
            if given
        ]
        if len(shapes) != 1:
            found = "; ".join(shapes) if shapes else "none"
            yield (
                f"`{at}` needs exactly one shape: a rectangle (width_m and height_m > 0), "
                f"a disc (radius_m > 0) or at least 3 vertices (found: {found})"
            )
            continue
        if region.vertices and not is_convex_polygon(region.vertices):
            yield (
                f"`{at}.vertices` must list a convex polygon with non-zero area, vertex after "
                f"vertex around it (build other shapes from several regions)"
            )
        if region.ground_mu is None and region.traction_mu is None:
            yield f"`{at}` sets neither ground_mu nor traction_mu: expected at least one"
        reach = _region_reach(region)
        if reach > COORDINATE_MAX_M:
            yield (
                f"`{at}` reaches {reach:.3g} m from the origin: expected it inside the "
                f"coordinates' ±{COORDINATE_MAX_M:g} m"
            )


def _region_reach(region: FloorRegion) -> float:
    """How far from the origin (in x or y) the region reaches."""
    if region.is_disc:
        return max(abs(region.x_m), abs(region.y_m)) + region.radius_m
    return max(max(abs(x), abs(y)) for x, y in region.polygon())


# ---------------------------------------------------------------------- disturbances


def _disturbances(scenario: Scenario) -> Iterator[str]:
    draws, box = scenario.disturbances.box, scenario.box
    for name in ("mass_kg", "ground_mu", "com_x_m", "com_y_m"):
        bounds = getattr(draws, name)
        if bounds is not None and bounds[0] > bounds[1]:
            yield (
                f"`$.disturbances.box.{name}` ({bounds[0]:g}, {bounds[1]:g}): expected "
                f"[low, high] with low <= high"
            )
            return
    for name, side, what in (
        ("com_x_m", box.depth_m, "depth_m"),
        ("com_y_m", box.width_m, "width_m"),
    ):
        bounds = getattr(draws, name)
        if bounds is not None and max(abs(bounds[0]), abs(bounds[1])) > side / 4.0:
            yield (
                f"`$.disturbances.box.{name}` reaches {max(map(abs, bounds)):g} m: expected "
                f"at most a quarter of `$.box.{what}` ({side / 4.0:g} m), so that every "
                f"friction support point of the box still carries weight"
            )
    for i, push in enumerate(scenario.disturbances.push):
        yield from push_problems(push, f"$.disturbances.push[{i}]", scenario)


def push_problems(push: Push, at: str, scenario: Scenario | None) -> Iterator[str]:
    """What is wrong with one push (a scenario's or a fault plan's, at field path ``at``).

    Without a scenario only the push's own fields are related; with one, the push is checked
    against the box and the run's length as well.
    """
    if (push.impulse_ns is None) == (push.force_n is None):
        yield f"`{at}` needs exactly one of impulse_ns (N·s, all at once) or force_n (N)"
        return
    if push.force_n is not None and push.duration_s is None:
        yield f"`{at}.duration_s` is required with force_n (how long the force acts, s)"
        return
    if push.impulse_ns is not None and push.duration_s is not None:
        yield f"`{at}.duration_s` does not apply to an impulse (use force_n for a force over time)"
        return
    if scenario is None:
        return
    box = scenario.box
    if abs(push.x_m) > box.depth_m / 2.0 or abs(push.y_m) > box.width_m / 2.0:
        yield (
            f"`{at}` acts at ({push.x_m:g}, {push.y_m:g}) in the box frame: expected a point on "
            f"the box, |x_m| <= {box.depth_m / 2.0:g} and |y_m| <= {box.width_m / 2.0:g}"
        )
    if push.at_s >= scenario.sim.max_time_s:
        yield (
            f"`{at}.at_s` ({push.at_s:g}) is not before `$.sim.max_time_s` "
            f"({scenario.sim.max_time_s:g}): the push would never happen"
        )
    drawn = scenario.disturbances.box.mass_kg
    lightest = box.mass_kg if drawn is None else min(drawn)
    delta_v = push.impulse_total_ns / lightest
    if delta_v > MAX_PUSH_DELTA_V_MPS:
        yield (
            f"`{at}` gives the box ({lightest:g} kg at its lightest) {delta_v:.3g} m/s: expected "
            f"at most {MAX_PUSH_DELTA_V_MPS:g} m/s (a push, not a collision)"
        )


# ---------------------------------------------------------------------- several teams

# The field paths of a team's own tables as a one-team scenario names them, and where they are
# in a ``[[teams]]`` file (the robot hardware ``$.robot.`` is the world's, not ``$.robots``).
_TEAM_TABLES = ("box", "truck", "robots", "roles")


def teams_problems(scenario: Scenario) -> Iterator[str]:
    """A ``[[teams]]`` scenario: names unique, robot ids unique across the world, each team
    sound as a one-team scenario (its paths under ``$.teams[i]``), and no team's bodies on
    another's at the start."""
    yield from _team_names_and_ids(scenario)
    if scenario.disturbed:
        yield (
            "`$.floor` / `$.disturbances` with `$.teams`: floor regions, box draws, pushes and "
            "wheel noise are built for one team's box and robots; expected none in a scenario "
            "with several teams (not built yet)"
        )
    for i, world in enumerate(scenario.team_worlds()):
        own_strategy = scenario.teams[i].strategy is not None
        for problem in _one_team(world.scenario):
            yield _in_team(problem, i, own_strategy)
    yield from _teams_apart(scenario)


def _one_team(scenario: Scenario) -> Iterator[str]:
    """What a team must satisfy alone: as a one-team scenario, its own parts."""
    yield from _team(scenario)
    yield from _placement(scenario)
    yield from _goal(scenario)
    yield from _staffed(scenario)


def _in_team(problem: str, index: int, own_strategy: bool) -> str:
    tables = (*_TEAM_TABLES, "strategy") if own_strategy else _TEAM_TABLES
    for table in tables:
        problem = problem.replace(f"`$.{table}", f"`$.teams[{index}].{table}")
    return problem


def _team_names_and_ids(scenario: Scenario) -> Iterator[str]:
    from bus_schemas.scenario import MAX_ROBOTS  # the scenario module imports this one

    first_name: dict[str, int] = {}
    first_id: dict[str, str] = {}
    count = 0
    for i, team in enumerate(scenario.teams):
        if team.name in first_name:
            yield (
                f"`$.teams[{i}].name` ({team.name!r}) is also `$.teams[{first_name[team.name]}]"
                ".name`: expected every team's name to be unique (it is its key prefix)"
            )
        first_name.setdefault(team.name, i)
        for j, robot in enumerate(team.robots):
            at = f"$.teams[{i}].robots[{j}]"
            count += 1
            if robot.id in first_id and not first_id[robot.id].startswith(f"$.teams[{i}]."):
                yield (
                    f"`{at}.id` ({robot.id!r}) is also `{first_id[robot.id]}.id`: expected "
                    "robot ids unique across the world (each names a body and a process)"
                )
            first_id.setdefault(robot.id, at)
    if count > MAX_ROBOTS:
        yield f"`$.teams` has {count} robots in all: expected at most {MAX_ROBOTS} in the world"


def _teams_apart(scenario: Scenario) -> Iterator[str]:
    """No robot on another robot or on another team's box, no box on another box."""
    radius = scenario.robot.radius_m
    robots: list[tuple[int, Body]] = []
    boxes: list[tuple[int, Body]] = []
    for i, team in enumerate(scenario.teams):
        box = team.box
        boxes.append((i, Body(f"$.teams[{i}].box", (box.x_m, box.y_m), polygon=box.corners())))
        robots += [
            (i, Body(f"$.teams[{i}].robots[{j}]", (robot.x_m, robot.y_m), radius))
            for j, robot in enumerate(team.robots)
        ]
    rules: list[tuple[list[tuple[int, Body]], list[tuple[int, Body]], str]] = [
        (robots, robots, "every robot to start apart from every other team's"),
        (robots, boxes, "the robots to start outside every other team's box"),
        (boxes, boxes, "the teams' boxes to start apart"),
    ]
    for group_a, group_b, expected in rules:
        for ta, a in group_a:
            for tb, b in group_b:
                if ta >= tb if group_a is group_b else ta == tb:
                    continue
                overlap = depth(a, b)
                if overlap > TOUCH_TOLERANCE_M:
                    yield f"`{a.path}` overlaps `{b.path}` by {overlap:.3g} m: expected {expected}"
