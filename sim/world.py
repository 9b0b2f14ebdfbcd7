"""The simulated world: the only module of pushwatch that imports pymunk.

A top-down pymunk 7 model (gravity off, SI units) built from a :class:`Scenario` and a seed:

* **Box**: a dynamic rectangle moved only by contact. Ground friction is a grid of pivot joints
  to the static body with ``max_bias = 0`` and a capped force, which is Coulomb friction spread
  over the footprint, so off-centre pushes yaw the box as they should (notes/sim-pymunk.md §1).
* **Robots**: dynamic circles, each dragged by a kinematic control body through one pivot per
  wheel contact. The control body is re-aimed along the robot's heading before *every* substep,
  so the pivots forbid lateral slip up to the traction limit μ·m·g and the robot still collides.
* **Obstacles**: static convex polygons. **Truck**: a kinematic body with no shape, so it moves at
  its constant velocity and nothing can touch it.
* **Who collides with whom**: pushers with the box, obstacles and each other; the box with
  obstacles; the watcher with obstacles only (otherwise, parked at the truck, it would block the
  box's last metre).
* **Several teams** (a scenario's ``[[teams]]``): one box and one truck per team, every team's
  robots, all in the one space. Another team's box and pushers are bodies like one's own (boxes
  collide with each other and with every pusher; a watcher still meets obstacles only), and
  each robot's lidar and box fan see another team's box and robots as they see obstacles; its
  box fan reads its own team's box, its camera its own team's truck. A contact between bodies of
  two teams is a collision of both teams. Each team's truth, goal and counts are its own.

Disturbances (sim/disturbances.py; none by default):

* **Floor regions** with their own friction: before every physics step each of the box's
  support points and each wheel contact takes the coefficient of the region it is on (its
  joint's force cap is μ times the weight it carries).
* **The box's parameters** drawn from ranges: mass, floor friction and a centre-of-mass offset
  (pymunk's centre of gravity; the weight over the support points shifts with it, so the
  heavier side drags more). The box's pose is still its geometric centre's.
* **Pushes** on the box: an impulse at the start of a control tick, or a force applied before
  every physics step for its duration, at a box-frame point; from the scenario or, through
  ``extra_pushes``, from a fault plan. What begins at a tick is :meth:`World.disturbance`.
* **Wheel noise**: the wheels turn at the commanded speed times a per-wheel scale and a
  per-tick noise factor (the robot's own streams), after the motor's [0, φ̇_MAX] clamp.

Determinism: everything is added in a fixed order, dt is fixed, and the only randomness is the
sensor noise streams of :class:`sim.sensors.SensorNoise` and the disturbance streams, each
seeded from the run's seed and its own name. Same scenario + seed + pushes + commands (and the
same sequence of readings) ⇒ bit-identical results.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import pymunk
from pymunk._chipmunk_cffi import ffi as _ffi
from pymunk._chipmunk_cffi import lib as _chipmunk

from bus_schemas.geometry import wrap_angle
from bus_schemas.messages import (
    METRES_MAX,
    BoxSensing,
    Header,
    LidarScan,
    Pose2,
    RobotPose,
    RobotTruth,
    TargetSighting,
)
from bus_schemas.scenario import (
    InitialPose,
    ObstacleSpec,
    Push,
    RobotParams,
    RobotSpec,
    Scenario,
)
from sim.disturbances import (
    BoxDraw,
    Candidates,
    FloorMap,
    ScheduledPush,
    WheelSlip,
    draw_box,
    push_schedule,
    region_among,
    support_weights,
)
from sim.sensors import SensorNoise, Truth

__all__ = ["AppliedPush", "DisturbanceState", "ObstacleContact", "Truth", "World"]

GRAVITY_MPS2 = 9.81
WHEEL_LIMIT_TOLERANCE_RADPS = 1e-9  # rounding in an agent's arithmetic is not a violation
FRICTION_GRID = (2, 4)  # support points along the box's depth (x) and width (y); see the notes
OBSTACLE_FRICTION = 0.5  # like every other shape; Chipmunk multiplies the two shapes' values

# Collision categories (bits) and the masks that say who collides with whom.
CAT_BOX = 1 << 0
CAT_PUSHER = 1 << 1
CAT_WATCHER = 1 << 2
CAT_OBSTACLE = 1 << 3
# With several teams, each team's box and robots also carry their team's bit, so that a robot's
# sensors can see every other team's bodies (and not its own team's, as before).
CAT_FIRST_TEAM = 1 << 8
_BOX_FILTER = pymunk.ShapeFilter(categories=CAT_BOX, mask=CAT_PUSHER | CAT_OBSTACLE)
_OBSTACLE_FILTER = pymunk.ShapeFilter(
    categories=CAT_OBSTACLE, mask=CAT_BOX | CAT_PUSHER | CAT_WATCHER
)
_PUSHER_MASK = CAT_BOX | CAT_OBSTACLE | CAT_PUSHER
_WATCHER_MASK = CAT_OBSTACLE

# Query filters: a query passes a shape when its categories meet the shape's mask and its mask
# meets the shape's categories, so the default (all) categories with a narrow mask select.
_SEES_OBSTACLES = pymunk.ShapeFilter(mask=CAT_OBSTACLE)
_SEES_BOX_OR_OBSTACLES = pymunk.ShapeFilter(mask=CAT_BOX | CAT_OBSTACLE)

# Collision types, for the contact callbacks.
_TYPE_BOX = 1
_TYPE_OBSTACLE = 2
_TYPE_FIRST_ROBOT = 3


class ObstacleContact(NamedTuple):
    """One contact begin between the box or a robot and an obstacle."""

    tick: int  # the control tick at whose end it was seen
    body: str  # "box" or a robot's name
    obstacle_index: int  # position in the scenario's obstacle list


class AppliedPush(NamedTuple):
    """A push as the world applies it: world-frame impulse, where, for how long."""

    source: str  # "scenario" or the fault rule's name
    impulse_x_ns: float
    impulse_y_ns: float
    duration_s: float  # 0: an impulse, all at once
    x_m: float  # the world point it acts at, at its start
    y_m: float


class DisturbanceState(NamedTuple):
    """What the world does to the run at this tick that no agent commanded (truth only)."""

    box_mass_kg: float
    box_com_x_m: float  # box frame, from the geometric centre
    box_com_y_m: float
    box_ground_mu: float  # weight-weighted over the support points, now
    traction_mu: dict[str, float]  # each robot's, the mean of its two wheel contacts, now
    wheel_scales: dict[str, tuple[float, float]]  # each robot's per-run (left, right) scales
    pushes: list[AppliedPush]  # those that begin at this tick


class _ActivePush(NamedTuple):
    source: str
    force_x_n: float
    force_y_n: float
    local_x_m: float  # where on the box (its frame, from the body's origin)
    local_y_m: float
    substeps: int  # how many physics steps it still acts for


def _clamp_wheel(phi_radps: float, phi_max_radps: float) -> tuple[float, bool]:
    """The speed the motor can actually run, and whether the command asked for more (or less)."""
    if not math.isfinite(phi_radps):
        return 0.0, True
    violated = (
        phi_radps < -WHEEL_LIMIT_TOLERANCE_RADPS
        or phi_radps > phi_max_radps + WHEEL_LIMIT_TOLERANCE_RADPS
    )
    return min(max(phi_radps, 0.0), phi_max_radps), violated


class _DiffDrive:
    """A differential-drive robot: a dynamic circle dragged by a kinematic control body."""

    __slots__ = (
        "_body_cp",
        "_ctrl_cp",
        "axle_m",
        "body",
        "ctrl",
        "half_weight_n",
        "name",
        "phi_l_radps",
        "phi_max_radps",
        "phi_r_radps",
        "radius_m",
        "shape",
        "speed_mps",
        "turn_rate_radps",
        "wheel_joints",
        "wheel_radius_m",
        "wheel_regions",
    )

    def __init__(
        self,
        space: pymunk.Space,
        name: str,
        start: InitialPose,
        params: RobotParams,
        shape_filter: pymunk.ShapeFilter,
        collision_type: int,
    ) -> None:
        self.name = name
        self.radius_m = params.radius_m
        self.wheel_radius_m = params.wheel_radius_m
        self.axle_m = params.axle_m
        self.phi_max_radps = params.phi_max_radps
        self.phi_l_radps = 0.0  # as commanded (clamped), before wheel noise
        self.phi_r_radps = 0.0
        self.speed_mps = 0.0
        self.turn_rate_radps = 0.0
        self.half_weight_n = params.mass_kg * GRAVITY_MPS2 / 2.0  # what each wheel carries
        self.wheel_regions = [-1, -1]  # the floor region under each wheel (-1: plain floor)

        moment = pymunk.moment_for_circle(params.mass_kg, 0.0, params.radius_m)
        self.body = pymunk.Body(params.mass_kg, moment)
        self.body.position = (start.x_m, start.y_m)
        self.body.angle = start.theta_rad
        self.shape = pymunk.Circle(self.body, params.radius_m)
        self.shape.friction = params.friction
        self.shape.elasticity = 0.0
        self.shape.filter = shape_filter
        self.shape.collision_type = collision_type

        self.ctrl = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.ctrl.position = self.body.position
        self.ctrl.angle = self.body.angle
        # One pivot per wheel contact, each carrying half the traction limit. max_bias = 0: the
        # joints only match velocities (friction), they never pull the robot back to a position.
        traction_n = params.traction_mu * params.mass_kg * GRAVITY_MPS2
        half_axle = params.axle_m / 2.0
        joints = []
        for side in (1.0, -1.0):
            anchor = (0.0, side * half_axle)
            joint = pymunk.PivotJoint(self.ctrl, self.body, anchor, anchor)
            joint.max_force = traction_n / 2.0
            joint.max_bias = 0.0
            joints.append(joint)
        space.add(self.body, self.shape, self.ctrl, *joints)
        self.wheel_joints = tuple(joint._constraint for joint in joints)  # left (+y), right
        # pymunk's Body properties are Python wrappers (a __setattr__ hook, an assert, the
        # property) around one chipmunk call each, and pre_step runs 3 robots × every substep:
        # there the wrappers cost more than the physics step. pre_step calls the same chipmunk
        # functions with the same arguments directly, so the results are the same.
        self._body_cp = self.body._body
        self._ctrl_cp = self.ctrl._body

    def command(self, phi_l_radps: float, phi_r_radps: float) -> None:
        self.phi_l_radps, self.phi_r_radps = phi_l_radps, phi_r_radps
        self.drive(phi_l_radps, phi_r_radps)

    def drive(self, phi_l_radps: float, phi_r_radps: float) -> None:
        """The wheels turn over the ground at these speeds (the command, or it with noise)."""
        r = self.wheel_radius_m
        self.speed_mps = r * (phi_r_radps + phi_l_radps) / 2.0
        self.turn_rate_radps = r * (phi_r_radps - phi_l_radps) / self.axle_m
        # A kinematic body keeps its velocities between steps: set what does not need re-aiming.
        self.ctrl.angular_velocity = self.turn_rate_radps
        if self.speed_mps == 0.0:
            self.ctrl.velocity = (0.0, 0.0)

    def pre_step(self) -> None:
        """Re-aim the control body along the robot's current heading (before every substep).

        With max_bias = 0 a wheel pivot only asks that the wheel point of the robot move like
        the same point of the control body: v_ctrl + ω_ctrl × r_wheel. The control body is
        kinematic (infinite mass), so its pose enters only through that ω × r term. Hence:
        its position never matters, its angle matters only while turning, and a robot with
        zero speed and zero turn rate needs nothing at all. Skipping those writes gives
        bit-identical results (checked against re-aiming everything) at ~40 % less cost.
        """
        speed = self.speed_mps
        turning = self.turn_rate_radps != 0.0
        if speed == 0.0 and not turning:
            return
        angle = _chipmunk.cpBodyGetAngle(self._body_cp)  # self.body.angle
        if turning:
            _chipmunk.cpBodySetAngle(self._ctrl_cp, angle)  # self.ctrl.angle = angle
        if speed != 0.0:  # self.ctrl.velocity = ...
            _chipmunk.cpBodySetVelocity(
                self._ctrl_cp, (speed * math.cos(angle), speed * math.sin(angle))
            )

    def pose(self) -> Pose2:
        x, y = self.body.position
        return Pose2(x_m=x, y_m=y, theta_rad=wrap_angle(self.body.angle))


class _RayCaster:
    """``Space.segment_query_first`` with radius 0, reduced to what the sensors use.

    The sensors cast ~13 rays per tick. pymunk's wrapper allocates a query struct and builds a
    Shape lookup, two Vec2d and a result tuple for every ray, several times the cost of the
    query itself; this makes the same chipmunk call into one reused struct and returns only the
    hit shape (chipmunk's pointer) and alpha, so the readings are the same.
    """

    __slots__ = ("_info", "_space")

    def __init__(self, space: pymunk.Space) -> None:
        self._space = space._space
        self._info = _ffi.new("cpSegmentQueryInfo *")

    def first(
        self, start: tuple[float, float], end: tuple[float, float], query: pymunk.ShapeFilter
    ) -> tuple[object, float] | None:
        """(the first shape hit, as a chipmunk pointer; the hit's alpha along the ray) or None."""
        shape = _chipmunk.cpSpaceSegmentQueryFirst(self._space, start, end, 0.0, query, self._info)
        if not shape:
            return None
        return shape, self._info.alpha


class _Obstacle(NamedTuple):
    shape: pymunk.Poly
    vertices: tuple[tuple[float, float], ...]
    centre_x_m: float
    centre_y_m: float
    bound_radius_m: float  # every vertex is within this of the centre: for cheap culling


class _Fan(NamedTuple):
    """Ray directions of a sensor in its robot's frame."""

    angle_min_rad: float
    angle_increment_rad: float
    cos: tuple[float, ...]
    sin: tuple[float, ...]


def _make_fan(angle_min_rad: float, angle_increment_rad: float, count: int) -> _Fan:
    angles = [angle_min_rad + k * angle_increment_rad for k in range(count)]
    return _Fan(
        angle_min_rad,
        angle_increment_rad,
        tuple(math.cos(a) for a in angles),
        tuple(math.sin(a) for a in angles),
    )


def _collision_class(spec: RobotSpec) -> tuple[int, int]:
    """A robot that can push meets the box and the other pushers; one that only watches drives
    through them (it maps ahead and never touches the formation): obstacles stop both."""
    if "push" in spec.capabilities:
        return CAT_PUSHER, _PUSHER_MASK
    return CAT_WATCHER, _WATCHER_MASK


def _team_bit(team: int) -> int:
    return CAT_FIRST_TEAM << team


class World:
    """The box, three robots, static obstacles and a moving truck, stepped per control tick
    (with several teams: a box, a truck and the robots of each)."""

    def __init__(
        self, scenario: Scenario, seed: int, extra_pushes: Sequence[tuple[str, Push]] = ()
    ) -> None:
        """``extra_pushes``: (source, push) pairs beyond the scenario's own, e.g. a fault
        plan's push rules (source: the rule's name)."""
        sim = scenario.sim
        if sim.physics_hz % sim.control_hz:
            raise ValueError("physics_hz must be a multiple of control_hz")
        self._teams = scenario.team_worlds()
        self._several = len(self._teams) > 1
        if self._several and (extra_pushes or scenario.disturbed):
            raise ValueError("disturbances and pushes act on one box: not with several teams")
        self._team_index = {world.name: t for t, world in enumerate(self._teams)}
        self._team_of = {
            robot.id: t for t, world in enumerate(self._teams) for robot in world.scenario.team
        }
        self._collisions_by_team = [0] * len(self._teams)
        self._teams_contacts = 0  # contact begins between two teams' bodies
        self._violations_by_team = [0] * len(self._teams)
        self.scenario = scenario
        self.seed = seed
        self.control_period_ns = 1_000_000_000 // sim.control_hz
        self.physics_dt_s = 1.0 / sim.physics_hz
        self.substeps = sim.physics_hz // sim.control_hz
        self._tick = 0
        self._obstacle_collisions = 0
        self._wheel_limit_violations = 0
        self._collision_events: list[ObstacleContact] = []
        self._box_contacts: set[str] = set()
        self._carried_off: list[str] = []
        self._noise = SensorNoise(scenario.noise, seed)
        self._floor = FloorMap(scenario.floor)
        self.box_draw: BoxDraw = draw_box(self._teams[0].scenario.box, scenario, seed)
        self._pushes = push_schedule(scenario, extra_pushes, self.control_period_ns)
        self._next_push = 0  # index of the first scheduled push not yet begun
        self._active_pushes: list[_ActivePush] = []
        # Per support point of the box's floor friction: its local anchor, its share of the
        # weight, its joint (chipmunk's) and the floor region it is on.
        self._support_local: list[tuple[float, float]] = []
        self._support_share: list[float] = []  # of the box's weight
        self._support_joints: list[object] = []
        self._support_regions: list[int] = []
        # The floor's broad phase: per tick, the regions each body may touch (see _near_floor).
        self._box_floor: Candidates = ()
        self._wheel_floor: list[Candidates] = []
        self._all_plain = [-1] * (FRICTION_GRID[0] * FRICTION_GRID[1])

        self._space = pymunk.Space()
        self._space.gravity = (0.0, 0.0)
        self._space.iterations = sim.iterations
        self._space.collision_slop = sim.collision_slop_m
        # Insertion order is part of the result (notes §5): box, obstacles, robots, truck;
        # with several teams: every team's box, the obstacles, every robot, every truck.
        self._boxes = [self._add_box(t) for t in range(len(self._teams))]
        self._box_body, self._box_shape = self._boxes[0]
        self._obstacles = [self._add_obstacle(spec) for spec in scenario.obstacles]
        self._obstacle_index: dict[pymunk.Shape, int] = {
            o.shape: i for i, o in enumerate(self._obstacles)
        }
        self._robots = self._add_robots()
        self._drives = tuple(self._robots.values())
        wheels = scenario.disturbances.wheels
        self._slips: dict[str, WheelSlip] | None = None
        if wheels.scale_sigma > 0.0 or wheels.noise_sigma > 0.0:
            self._slips = {d.name: WheelSlip(wheels, seed, d.name) for d in self._drives}
        self._trucks = [self._add_truck(world.scenario) for world in self._teams]
        self._truck = self._trucks[0]
        self._install_contact_callbacks()
        self._rays = _RayCaster(self._space)
        self._box_shape_cp = self._box_shape._shape  # what _RayCaster.first reports for the box
        self._box_shape_cps = [shape._shape for _, shape in self._boxes]
        self._watched_bodies: tuple[tuple[str, object], ...] = (
            ("box", self._box_body._body),
            *((drive.name, drive.body._body) for drive in self._drives),
            ("truck", self._truck._body),
            *(
                (f"box of team {w.name}", b._body)
                for w, (b, _) in zip(self._teams[1:], self._boxes[1:], strict=True)
            ),
            *(
                (f"truck of team {w.name}", t._body)
                for w, t in zip(self._teams[1:], self._trucks[1:], strict=True)
            ),
        )  # for divergence(): chipmunk's own bodies
        # What each team's sensors see: obstacles, and every other team's bodies.
        count = len(self._teams)
        others = [sum(_team_bit(u) for u in range(count) if u != t) for t in range(count)]
        self._sees_obstacles = [pymunk.ShapeFilter(mask=CAT_OBSTACLE | bits) for bits in others]
        self._sees_box_or_obstacles = [
            pymunk.ShapeFilter(mask=CAT_BOX | CAT_OBSTACLE | bits) for bits in others
        ]

        sensors = scenario.sensors
        n = sensors.lidar_rays
        self._lidar_fan = _make_fan(-math.pi, 2.0 * math.pi / n, n)
        box_increment = sensors.box_fov_rad / sensors.box_rays
        self._box_fan = _make_fan(
            -sensors.box_fov_rad / 2.0 + box_increment / 2.0, box_increment, sensors.box_rays
        )
        self._box_bound_radii_m = [
            math.hypot(w.scenario.box.width_m, w.scenario.box.depth_m) / 2.0 for w in self._teams
        ]
        self._box_bound_radius_m = self._box_bound_radii_m[0]
        self._box_cp = self._box_body._body
        self._floor_reach_m = self._floor_margin_m()
        # The longest lever a push on the box can have about its centre of gravity.
        self._box_arm_m = self._box_bound_radius_m + math.hypot(
            self.box_draw.com_x_m, self.box_draw.com_y_m
        )
        if self._floor:
            self._near_floor()
            self._update_floor()

    # ------------------------------------------------------------------ construction

    def _add_box(self, team: int) -> tuple[pymunk.Body, pymunk.Poly]:
        """Team ``team``'s box (the first team's as drawn; another team's has no draws)."""
        spec = self._teams[team].scenario.box
        drawn = self.box_draw if team == 0 else draw_box(spec, self.scenario, self.seed)
        size = (spec.depth_m, spec.width_m)  # heading is +x, so depth is along x
        # The moment of a uniform box, about the centre of mass wherever it is: a load that
        # moves the centre of mass is not modelled in detail, only where it puts the weight.
        body = pymunk.Body(drawn.mass_kg, pymunk.moment_for_box(drawn.mass_kg, size))
        if drawn.com_x_m or drawn.com_y_m:
            # First, then the angle, then the position: chipmunk keeps the centre of gravity's
            # world position and derives the origin from it, so a centre of gravity or an angle
            # set after the position would move the box's origin (pymunk's position, the box's
            # geometric centre, which the truth reports) by the turned offset.
            body.center_of_gravity = (drawn.com_x_m, drawn.com_y_m)
        body.angle = spec.theta_rad
        body.position = (spec.x_m, spec.y_m)
        shape = pymunk.Poly.create_box(body, size)
        shape.friction = spec.friction
        shape.elasticity = 0.0
        shape.filter = _BOX_FILTER
        shape.collision_type = _TYPE_BOX
        if self._several:  # boxes of two teams meet; sensors of other teams see it
            shape.filter = pymunk.ShapeFilter(
                categories=CAT_BOX | _team_bit(team), mask=CAT_PUSHER | CAT_OBSTACLE | CAT_BOX
            )
            shape.collision_type = self._box_type(team)
        self._space.add(body, shape)
        self._add_ground_friction(body, size, drawn, record=team == 0)
        return body, shape

    def _box_type(self, team: int) -> int:
        """The collision type of team ``team``'s box: the one box's, or after every robot's."""
        return _TYPE_BOX if team == 0 else _TYPE_FIRST_ROBOT + len(self._team_of) + team

    def _add_ground_friction(
        self, body: pymunk.Body, size: tuple[float, float], drawn: BoxDraw, *, record: bool
    ) -> None:
        """Coulomb friction at a grid of support points, each carrying its share of m·g
        (equal ones with the centre of mass at the centre; see ``support_weights``). Only the
        first team's box is ``record``ed for the floor and the disturbances (a scenario of
        several teams has neither: scenario_checks)."""
        nx, ny = FRICTION_GRID
        depth, width = size
        points = [
            ((i + 0.5) / nx * depth - depth / 2.0, (j + 0.5) / ny * width - width / 2.0)
            for i in range(nx)
            for j in range(ny)
        ]
        for local, share in zip(
            points, support_weights(points, drawn.com_x_m, drawn.com_y_m), strict=True
        ):
            joint = pymunk.PivotJoint(
                self._space.static_body, body, body.local_to_world(local), local
            )
            joint.max_bias = 0.0
            joint.max_force = drawn.ground_mu * drawn.mass_kg * GRAVITY_MPS2 * share
            self._space.add(joint)
            if not record:
                continue
            self._support_local.append(local)
            self._support_share.append(share)
            self._support_joints.append(joint._constraint)
            self._support_regions.append(-1)

    def _add_obstacle(self, spec: ObstacleSpec) -> _Obstacle:
        shape = pymunk.Poly(self._space.static_body, spec.polygon())
        shape.friction = OBSTACLE_FRICTION
        shape.elasticity = 0.0
        shape.filter = _OBSTACLE_FILTER
        shape.collision_type = _TYPE_OBSTACLE
        self._space.add(shape)
        # pymunk keeps the convex hull, counter-clockwise: report what it actually simulates.
        vertices = tuple((float(v.x), float(v.y)) for v in shape.get_vertices())
        cx = sum(x for x, _ in vertices) / len(vertices)
        cy = sum(y for _, y in vertices) / len(vertices)
        bound = max(math.hypot(x - cx, y - cy) for x, y in vertices)
        return _Obstacle(shape, vertices, cx, cy, bound)

    def _add_robots(self) -> dict[str, _DiffDrive]:
        """One body per robot of the scenario's team, in its order (the table form: watcher,
        pusher_l, pusher_r, as always: the same groups and collision types)."""
        params = self.scenario.robot
        robots: dict[str, _DiffDrive] = {}
        for index, spec in enumerate(self.scenario.world_team()):
            category, mask = _collision_class(spec)
            if self._several:  # other teams' sensors see it
                category |= _team_bit(self._team_of[spec.id])
            # A group of its own per robot: its queries skip its own shape.
            shape_filter = pymunk.ShapeFilter(group=index + 1, categories=category, mask=mask)
            robots[spec.id] = _DiffDrive(
                self._space, spec.id, spec.start, params, shape_filter, _TYPE_FIRST_ROBOT + index
            )
        return robots

    def _add_truck(self, scenario: Scenario) -> pymunk.Body:
        spec = scenario.truck
        truck = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        truck.position = (spec.x_m, spec.y_m)
        truck.angle = spec.theta_rad
        truck.velocity = (spec.vx_mps, spec.vy_mps)
        self._space.add(truck)  # no shape: a marker that moves and that nothing touches
        return truck

    def _install_contact_callbacks(self) -> None:
        space = self._space
        if self._several:
            self._install_team_callbacks()
            return
        space.on_collision(_TYPE_BOX, _TYPE_OBSTACLE, begin=self._on_obstacle_contact, data="box")
        for drive in self._drives:
            space.on_collision(
                drive.shape.collision_type,
                _TYPE_OBSTACLE,
                begin=self._on_obstacle_contact,
                data=drive.name,
            )
            space.on_collision(
                drive.shape.collision_type,
                _TYPE_BOX,
                begin=self._on_box_touch,
                separate=self._on_box_release,
                data=drive.name,
            )

    def _install_team_callbacks(self) -> None:
        """Several teams: each box and robot meets obstacles as before, each robot touches its
        own team's box as before; a contact between two teams' bodies (a box with a box, a
        robot with another team's box or robot) is a collision of both teams."""
        space, n = self._space, len(self._teams)
        self._body_team: dict[str, int] = {}
        for t, world in enumerate(self._teams):
            name = f"box of team {world.name}"
            self._body_team[name] = t
            space.on_collision(
                self._box_type(t), _TYPE_OBSTACLE, begin=self._on_obstacle_contact, data=name
            )
            for u in range(t + 1, n):
                space.on_collision(
                    self._box_type(t), self._box_type(u), begin=self._on_teams_contact,
                    data=(t, u),
                )  # fmt: skip
        for drive in self._drives:
            team, kind = self._team_of[drive.name], drive.shape.collision_type
            self._body_team[drive.name] = team
            space.on_collision(
                kind, _TYPE_OBSTACLE, begin=self._on_obstacle_contact, data=drive.name
            )
            for u in range(n):
                if u == team:
                    space.on_collision(
                        kind, self._box_type(u), begin=self._on_box_touch,
                        separate=self._on_box_release, data=drive.name,
                    )  # fmt: skip
                else:
                    space.on_collision(
                        kind, self._box_type(u), begin=self._on_teams_contact, data=(team, u)
                    )
            for other in self._drives:
                u = self._team_of[other.name]
                if u != team and kind < other.shape.collision_type:
                    space.on_collision(
                        kind, other.shape.collision_type, begin=self._on_teams_contact,
                        data=(team, u),
                    )  # fmt: skip

    def _on_teams_contact(
        self, _arbiter: pymunk.Arbiter, _space: pymunk.Space, teams: tuple[int, int]
    ) -> None:
        self._teams_contacts += 1
        for team in teams:
            self._collisions_by_team[team] += 1

    def _on_obstacle_contact(
        self, arbiter: pymunk.Arbiter, _space: pymunk.Space, body: str
    ) -> None:
        self._obstacle_collisions += 1
        if self._several:
            self._collisions_by_team[self._body_team[body]] += 1
        # The arbiter lists the shapes in the order of the handler's types: obstacle second.
        index = self._obstacle_index.get(arbiter.shapes[1], -1)
        self._collision_events.append(ObstacleContact(self._tick + 1, body, index))

    def _on_box_touch(self, _arbiter: pymunk.Arbiter, _space: pymunk.Space, robot: str) -> None:
        self._box_contacts.add(robot)

    def _on_box_release(self, _arbiter: pymunk.Arbiter, _space: pymunk.Space, robot: str) -> None:
        self._box_contacts.discard(robot)

    # ------------------------------------------------------------------ clock and commands

    @property
    def tick(self) -> int:
        """Control ticks advanced so far."""
        return self._tick

    @property
    def sim_time_ns(self) -> int:
        return self._tick * self.control_period_ns

    @property
    def obstacle_collisions(self) -> int:
        """Distinct contact begins between the box or any robot and any obstacle."""
        return self._obstacle_collisions

    @property
    def wheel_limit_violations(self) -> int:
        """Commands with a wheel speed outside [0, φ̇_MAX] (or not finite), counted once each."""
        return self._wheel_limit_violations

    @property
    def robot_names(self) -> tuple[str, ...]:
        return tuple(self._robots)

    def _drive(self, robot: str) -> _DiffDrive:
        try:
            return self._robots[robot]
        except KeyError:
            raise KeyError(f"unknown robot {robot!r}; robots: {', '.join(self._robots)}") from None

    @property
    def carried_off(self) -> tuple[str, ...]:
        """The robots taken out of the world (:meth:`carry_off`), in the order they went."""
        return tuple(self._carried_off)

    def carry_off(self, robot: str) -> bool:
        """Take a dead robot's body out of the world: it no longer collides, blocks or shows
        in a scan; its pose stays where it was. A simplification (README: "carried off"): a
        real team would have to push it aside or drive round it. False if already gone."""
        drive = self._drive(robot)
        if robot in self._carried_off:
            return False
        drive.command(0.0, 0.0)
        self._space.remove(*drive.body.constraints, drive.shape, drive.body, drive.ctrl)
        self._box_contacts.discard(robot)
        self._carried_off.append(robot)
        return True

    def set_wheels(self, robot: str, phi_l_radps: float, phi_r_radps: float) -> None:
        """Drive a robot's wheels, clamped to [0, φ̇_MAX] as the motor hardware would."""
        drive = self._drive(robot)
        if robot in self._carried_off:
            return  # nothing left to drive
        left, left_violated = _clamp_wheel(phi_l_radps, drive.phi_max_radps)
        right, right_violated = _clamp_wheel(phi_r_radps, drive.phi_max_radps)
        if left_violated or right_violated:
            self._wheel_limit_violations += 1
            self._violations_by_team[self._team_of[robot]] += 1
        drive.command(left, right)

    def stop(self, robot: str) -> None:
        """Wheels to 0: the simulator's command-timeout safety, never a violation."""
        self._drive(robot).command(0.0, 0.0)

    def advance(self) -> None:
        """One control period: every physics substep, with the robots re-aimed before each.

        Disturbances first: the pushes that begin at this tick, this tick's wheel noise; and,
        before every substep, the floor's friction under the box and the wheels and the forces
        of the pushes still acting.
        """
        step = self._space.step
        dt = self.physics_dt_s
        drives = self._drives
        if self._slips is not None:
            for drive in drives:
                f_l, f_r = self._slips[drive.name].factors()
                drive.drive(drive.phi_l_radps * f_l, drive.phi_r_radps * f_r)
        self._begin_pushes()
        floor = bool(self._floor)
        if floor:
            self._near_floor()
        for _ in range(self.substeps):
            if floor:
                self._update_floor()
            if self._active_pushes:
                self._apply_forces()
            for drive in drives:
                drive.pre_step()
            step(dt)
        self._tick += 1

    # ------------------------------------------------------------------ disturbances

    def _due_pushes(self) -> list[ScheduledPush]:
        """The scheduled pushes that begin at this tick."""
        due = []
        k = self._next_push
        while k < len(self._pushes) and self._pushes[k].tick <= self._tick:
            due.append(self._pushes[k])
            k += 1
        return due

    def _resolve(self, scheduled: ScheduledPush) -> tuple[AppliedPush, _ActivePush | None]:
        """A push in the world's terms now: its impulse vector and point (and, for a force,
        what acts every substep)."""
        push, body = scheduled.push, self._box_body
        direction = push.direction_rad + (body.angle if push.frame == "box" else 0.0)
        c, s = math.cos(direction), math.sin(direction)
        point = body.local_to_world((push.x_m, push.y_m))
        if push.impulse_ns is not None:
            total, duration, active = push.impulse_ns, 0.0, None
        else:
            assert push.force_n is not None and push.duration_s is not None  # checked on load
            substeps = max(1, round(push.duration_s / self.physics_dt_s))
            duration = substeps * self.physics_dt_s
            total = push.force_n * duration
            active = _ActivePush(
                scheduled.source, push.force_n * c, push.force_n * s, push.x_m, push.y_m, substeps
            )
        applied = AppliedPush(
            scheduled.source, total * c, total * s, duration, float(point.x), float(point.y)
        )
        return applied, active

    def _begin_pushes(self) -> None:
        for scheduled in self._due_pushes():
            applied, active = self._resolve(scheduled)
            self._next_push += 1
            if active is None:
                _chipmunk.cpBodyApplyImpulseAtWorldPoint(
                    self._box_cp,
                    (applied.impulse_x_ns, applied.impulse_y_ns),
                    (applied.x_m, applied.y_m),
                )
            else:
                self._active_pushes.append(active)

    def _apply_forces(self) -> None:
        """The forces of the pushes still acting, at their points on the box (chipmunk clears
        a body's force after every step, so they are applied before each one)."""
        body = self._box_body
        still: list[_ActivePush] = []
        for push in self._active_pushes:
            point = body.local_to_world((push.local_x_m, push.local_y_m))
            _chipmunk.cpBodyApplyForceAtWorldPoint(
                self._box_cp, (push.force_x_n, push.force_y_n), (point.x, point.y)
            )
            if push.substeps > 1:
                still.append(push._replace(substeps=push.substeps - 1))
        self._active_pushes = still

    def _floor_margin_m(self) -> float:
        """How much further than its speed at a tick's start a body can get in that tick,
        pushes aside (``_near_floor`` adds those): the box pushed by a robot at its top speed
        (with wheel noise), a robot accelerating at the floor's highest traction."""
        robot = self.scenario.robot
        period_s = self.control_period_ns / 1e9
        top_speed = (
            robot.wheel_radius_m
            * robot.phi_max_radps
            * self.scenario.disturbances.wheels.max_factor
        )
        highest_mu = max([robot.traction_mu, *(r.traction_mu or 0.0 for r in self.scenario.floor)])
        accel_gain = 0.5 * highest_mu * GRAVITY_MPS2 * period_s**2
        return period_s * top_speed + accel_gain + 0.01

    def _near_floor(self) -> None:
        """The floor's broad phase, once per tick: for the box and each robot, the regions its
        points can reach within the tick (a circle about it, of its size plus its speed's
        reach and ``_floor_reach_m``). Usually none: then its points are on the plain floor and
        the substeps test nothing. Exact: a point outside these regions' bounds is on none."""
        floor, period_s, reach = self._floor, self.control_period_ns / 1e9, self._floor_reach_m
        body = self._box_body
        # The origin's speed (the centre of gravity's, and the turn about it), and what the
        # forces still acting can add in this tick (an impulse is in the velocity already).
        speed = abs(body.velocity) + abs(body.angular_velocity) * self._box_bound_radius_m
        speed += sum(
            math.hypot(p.force_x_n, p.force_y_n) * p.substeps * self.physics_dt_s
            for p in self._active_pushes
        ) * (1.0 / body.mass + self._box_bound_radius_m * self._box_arm_m / body.moment)
        x, y = body.position
        radius = self._box_bound_radius_m + speed * period_s + reach
        self._box_floor = floor.near(x, y, radius, ground=True)
        wheels = []
        for drive in self._drives:
            x, y = drive.body.position
            radius = drive.axle_m / 2.0 + abs(drive.body.velocity) * period_s + reach
            wheels.append(floor.near(x, y, radius, ground=False))
        self._wheel_floor = wheels

    def _update_floor(self) -> None:
        """Each support point's and wheel's friction cap from the floor region it is on.

        Only a point that changed region is written (most steps none is). The points' world
        positions come from the bodies' origin and angle (the box's centre of gravity may be
        elsewhere; pymunk's position is the origin). Only the regions of the tick's broad
        phase are tested (``_near_floor``).
        """
        floor = self._floor
        plain_mu = self.box_draw.ground_mu
        regions = self._support_regions
        candidates = self._box_floor
        if candidates or regions != self._all_plain:
            position = _chipmunk.cpBodyGetPosition(self._box_cp)
            angle = _chipmunk.cpBodyGetAngle(self._box_cp)
            px, py, c, s = position.x, position.y, math.cos(angle), math.sin(angle)
            for k, (lx, ly) in enumerate(self._support_local):
                index = (
                    region_among(candidates, px + c * lx - s * ly, py + s * lx + c * ly)
                    if candidates
                    else -1
                )
                if index != regions[k]:
                    regions[k] = index
                    mu = floor.ground_mu(index, plain_mu)
                    cap = self._friction_cap(mu, self._support_share[k])
                    _chipmunk.cpConstraintSetMaxForce(self._support_joints[k], cap)
        plain_traction = self.scenario.robot.traction_mu
        for drive, candidates in zip(self._drives, self._wheel_floor, strict=True):
            if not candidates and drive.wheel_regions == [-1, -1]:
                continue
            position = _chipmunk.cpBodyGetPosition(drive._body_cp)
            angle = _chipmunk.cpBodyGetAngle(drive._body_cp)
            half = drive.axle_m / 2.0
            dx, dy = -math.sin(angle) * half, math.cos(angle) * half  # to the left wheel
            for w, side in enumerate((1.0, -1.0)):
                x, y = position.x + side * dx, position.y + side * dy
                index = region_among(candidates, x, y) if candidates else -1
                if index != drive.wheel_regions[w]:
                    drive.wheel_regions[w] = index
                    cap = floor.traction_mu(index, plain_traction) * drive.half_weight_n
                    _chipmunk.cpConstraintSetMaxForce(drive.wheel_joints[w], cap)

    def _friction_cap(self, mu: float, share: float) -> float:
        """μ times the weight a support point carries (written as μ·m·g·share, so that equal
        shares of 1/8 give the same float as the μ·m·g/8 of before)."""
        return mu * self.box_draw.mass_kg * GRAVITY_MPS2 * share

    def disturbance(self) -> DisturbanceState:
        """The disturbances at this tick: the box as drawn, the friction under the box and
        each robot now, the wheels' scales, and the pushes that begin at this tick (as
        :meth:`advance` will apply them). For the recording: no agent reads it."""
        floor, drawn = self._floor, self.box_draw
        box_mu = sum(
            floor.ground_mu(index, drawn.ground_mu) * share
            for index, share in zip(self._support_regions, self._support_share, strict=True)
        )
        plain = self.scenario.robot.traction_mu
        traction = {
            d.name: sum(floor.traction_mu(i, plain) for i in d.wheel_regions) / 2.0
            for d in self._drives
        }
        scales = {
            d.name: (1.0, 1.0) if self._slips is None else self._slips[d.name].scales()
            for d in self._drives
        }
        pushes = [self._resolve(p)[0] for p in self._due_pushes()]
        return DisturbanceState(
            drawn.mass_kg, drawn.com_x_m, drawn.com_y_m, box_mu, traction, scales, pushes
        )

    def take_collision_events(self) -> list[ObstacleContact]:
        """The obstacle contacts begun since the last call (for the simulator's event stream)."""
        events, self._collision_events = self._collision_events, []
        return events

    # ------------------------------------------------------------------ sensors

    # Each reading is the contract's message, stamped with the ``header`` the caller made (the
    # simulator's Outbox numbers each key's messages): what the world measures is what goes on
    # the bus and what the strategy reads, with no copy in between.

    def pose(self, robot: str) -> Pose2:
        """The robot's own pose (localisation), with the scenario's pose noise."""
        body = self._drive(robot).body
        x, y = body.position
        return self._noise.pose(robot, x, y, body.angle)

    def robot_pose(self, robot: str, header: Header) -> RobotPose:
        """:meth:`pose` as the robot's RobotPose message."""
        return RobotPose(header=header, robot=robot, pose=self.pose(robot))

    def lidar(self, robot: str, header: Header) -> LidarScan:
        """A 360° scan, rays counter-clockwise from -π (behind), that sees obstacles only."""
        fan = self._lidar_fan
        range_max = self.scenario.sensors.lidar_range_m
        body = self._drive(robot).body
        px, py = body.position
        ranges = [range_max] * len(fan.cos)
        team = self._team_of[robot]
        rays = self._lidar_candidates(px, py, body.angle, range_max, team)
        if rays:
            c, s = math.cos(body.angle), math.sin(body.angle)
            cast, sees = self._rays.first, self._sees_obstacles[team]
            for k in rays:
                dx = c * fan.cos[k] - s * fan.sin[k]
                dy = s * fan.cos[k] + c * fan.sin[k]
                end = (px + dx * range_max, py + dy * range_max)
                hit = cast((px, py), end, sees)
                if hit is not None:
                    ranges[k] = hit[1] * range_max
            self._noise.ranges(robot, "lidar", ranges, range_max)
        return LidarScan(
            header=header,
            robot=robot,
            angle_min_rad=fan.angle_min_rad,
            angle_increment_rad=fan.angle_increment_rad,
            range_max_m=range_max,
            ranges_m=ranges,
        )

    def _lidar_candidates(
        self, px: float, py: float, heading_rad: float, range_max: float, team: int = 0
    ) -> set[int]:
        """Rays that can hit an obstacle: those inside the angle its bounding circle subtends
        (with several teams: every other team's box and robots too, where they are now).

        Casting only these is exact (a polygon lies inside its bounding circle) and skips
        almost every query, since obstacles are usually out of range or small in the scan.
        """
        fan = self._lidar_fan
        n = len(fan.cos)
        rays: set[int] = set()
        circles = [(o.centre_x_m, o.centre_y_m, o.bound_radius_m) for o in self._obstacles]
        if self._several:
            circles += self._other_teams_circles(team)
        for centre_x_m, centre_y_m, bound_radius_m in circles:
            dx, dy = centre_x_m - px, centre_y_m - py
            distance = math.hypot(dx, dy)
            if distance - bound_radius_m > range_max:
                continue
            if distance <= bound_radius_m:
                return set(range(n))
            half = math.asin(bound_radius_m / distance) + 1e-9
            bearing = math.atan2(dy, dx) - heading_rad
            first = math.ceil((bearing - half - fan.angle_min_rad) / fan.angle_increment_rad)
            last = math.floor((bearing + half - fan.angle_min_rad) / fan.angle_increment_rad)
            rays.update(k % n for k in range(first, last + 1))
        return rays

    def _other_teams_circles(self, team: int) -> list[tuple[float, float, float]]:
        """Bounding circles (centre, radius) of every other team's box and robots, now."""
        circles = []
        for u, (body, _) in enumerate(self._boxes):
            if u != team:
                x, y = body.position
                circles.append((x, y, self._box_bound_radii_m[u]))
        for drive in self._drives:
            if self._team_of[drive.name] != team and drive.name not in self._carried_off:
                x, y = drive.body.position
                circles.append((x, y, drive.radius_m))
        return circles

    def target(self, robot: str, header: Header) -> TargetSighting:
        """Range and bearing (robot frame) of its team's truck centre, if in range and not
        occluded."""
        body = self._drive(robot).body
        px, py = body.position
        tx, ty = self._trucks[self._team_of[robot]].position
        distance = math.hypot(tx - px, ty - py)
        visible = distance <= self.scenario.sensors.target_range_m and (
            self._rays.first((px, py), (tx, ty), _SEES_OBSTACLES) is None
        )
        if not visible:
            return TargetSighting(
                header=header, robot=robot, visible=False, range_m=0.0, bearing_rad=0.0
            )
        bearing = math.atan2(ty - py, tx - px) - body.angle
        range_m, bearing_rad = self._noise.target(robot, distance, bearing)
        return TargetSighting(
            header=header, robot=robot, visible=True, range_m=range_m, bearing_rad=bearing_rad
        )

    def box_sensing(self, robot: str, header: Header) -> BoxSensing:
        """The front fan: distance from the robot's surface to the box; obstacles occlude."""
        fan = self._box_fan
        sensors = self.scenario.sensors
        range_max = sensors.box_range_m
        drive = self._drive(robot)
        body = drive.body
        px, py = body.position
        ranges = [range_max] * len(fan.cos)
        ray_length = drive.radius_m + range_max  # rays start at the centre, ranges at the surface
        team = self._team_of[robot]
        bx, by = self._boxes[team][0].position
        if math.hypot(bx - px, by - py) <= ray_length + self._box_bound_radii_m[team]:
            heading = body.angle
            c, s = math.cos(heading), math.sin(heading)
            cast, box_shape = self._rays.first, self._box_shape_cps[team]
            sees = self._sees_box_or_obstacles[team]
            for k in range(len(fan.cos)):
                dx = c * fan.cos[k] - s * fan.sin[k]
                dy = s * fan.cos[k] + c * fan.sin[k]
                end = (px + dx * ray_length, py + dy * ray_length)
                hit = cast((px, py), end, sees)
                if hit is not None and hit[0] == box_shape:
                    ranges[k] = min(max(hit[1] * ray_length - drive.radius_m, 0.0), range_max)
            self._noise.ranges(robot, "box", ranges, range_max)
        return BoxSensing(
            header=header,
            robot=robot,
            angle_min_rad=fan.angle_min_rad,
            angle_increment_rad=fan.angle_increment_rad,
            range_max_m=range_max,
            ranges_m=ranges,
            in_contact=robot in self._box_contacts,
        )

    # ------------------------------------------------------------------ ground truth

    def truth(self, team: str = "") -> Truth:
        """Exact poses and box contacts of a team (``team``: its name; "" the one team of a
        scenario without teams): its box, its truck, its robots. For the recorder and
        analysis, never for agents."""
        t = self._team_index[team]
        box, truck = self._boxes[t][0], self._trucks[t]
        bx, by = box.position
        tx, ty = truck.position
        robots = [
            RobotTruth(
                name=drive.name, pose=drive.pose(), box_contact=drive.name in self._box_contacts
            )
            for drive in self._drives
            if self._team_of[drive.name] == t
        ]
        return Truth(
            self._tick,
            self.sim_time_ns,
            Pose2(x_m=bx, y_m=by, theta_rad=wrap_angle(box.angle)),
            Pose2(x_m=tx, y_m=ty, theta_rad=wrap_angle(truck.angle)),
            robots,
        )

    @property
    def team_names(self) -> tuple[str, ...]:
        """The teams, in the scenario's order ("" alone without ``[[teams]]``)."""
        return tuple(self._team_index)

    def distance_to_goal_m(self, team: str = "") -> float:
        """The team's box centre to its truck centre."""
        t = self._team_index[team]
        bx, by = self._boxes[t][0].position
        tx, ty = self._trucks[t].position
        return math.hypot(tx - bx, ty - by)

    def goal_reached(self, team: str = "") -> bool:
        return self.distance_to_goal_m(team) <= self.scenario.sim.goal_distance_m

    def team_collisions(self, team: str = "") -> int:
        """Contact begins of the team's box or robots with an obstacle or another team's
        body (a one-team world: obstacle_collisions)."""
        if not self._several:
            return self._obstacle_collisions
        return self._collisions_by_team[self._team_index[team]]

    @property
    def collisions(self) -> int:
        """Every contact begin with an obstacle (obstacle_collisions) and, with several teams,
        between two teams' bodies, each counted once (a team's count has its own share)."""
        return self._obstacle_collisions + self._teams_contacts

    def team_wheel_limit_violations(self, team: str = "") -> int:
        return self._violations_by_team[self._team_index[team]]

    def divergence(self) -> str | None:
        """What has left the numbers the bus can carry, or None: a body whose position is not
        finite or beyond the messages' ±METRES_MAX, or whose angle is not finite.

        A diverged solver (a body given an infinite impulse: the 1e-300 kg box that the
        scenario bounds now refuse) turns poses into NaN, and the messages built from them
        could not be published. Asked every tick, so it reads the 5 bodies through chipmunk
        directly, as pre_step does (~1.6 µs against ~4.6 µs through pymunk's properties).
        """
        for name, body in self._watched_bodies:
            position = _chipmunk.cpBodyGetPosition(body)
            x, y, angle = position.x, position.y, _chipmunk.cpBodyGetAngle(body)
            if not (abs(x) <= METRES_MAX and abs(y) <= METRES_MAX):  # NaN fails both
                return f"the {name}'s position is ({x:.6g}, {y:.6g})"
            if not math.isfinite(angle):
                return f"the {name}'s angle is {angle}"
        return None

    def obstacle_polygons(self) -> list[list[tuple[float, float]]]:
        """World-frame vertices (counter-clockwise) of every obstacle, in scenario order."""
        return [list(obstacle.vertices) for obstacle in self._obstacles]
