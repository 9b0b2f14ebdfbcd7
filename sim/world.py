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

Determinism: everything is added in a fixed order, dt is fixed, and the only randomness is the
sensor noise streams of :class:`sim.sensors.SensorNoise`. Same scenario + seed + commands (and
the same sequence of readings) ⇒ bit-identical results.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import pymunk
from pymunk._chipmunk_cffi import ffi as _ffi
from pymunk._chipmunk_cffi import lib as _chipmunk

from bus_schemas.geometry import wrap_angle
from bus_schemas.keys import PUSHER_LEFT, PUSHER_RIGHT, WATCHER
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
from bus_schemas.scenario import InitialPose, ObstacleSpec, RobotParams, Scenario
from sim.sensors import SensorNoise, Truth

__all__ = ["ObstacleContact", "Truth", "World"]

GRAVITY_MPS2 = 9.81
WHEEL_LIMIT_TOLERANCE_RADPS = 1e-9  # rounding in an agent's arithmetic is not a violation
FRICTION_GRID = (2, 4)  # support points along the box's depth (x) and width (y); see the notes
OBSTACLE_FRICTION = 0.5  # like every other shape; Chipmunk multiplies the two shapes' values

# Collision categories (bits) and the masks that say who collides with whom.
CAT_BOX = 1 << 0
CAT_PUSHER = 1 << 1
CAT_WATCHER = 1 << 2
CAT_OBSTACLE = 1 << 3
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
        "name",
        "phi_max_radps",
        "radius_m",
        "shape",
        "speed_mps",
        "turn_rate_radps",
        "wheel_radius_m",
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
        self.speed_mps = 0.0
        self.turn_rate_radps = 0.0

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
        # pymunk's Body properties are Python wrappers (a __setattr__ hook, an assert, the
        # property) around one chipmunk call each, and pre_step runs 3 robots × every substep:
        # there the wrappers cost more than the physics step. pre_step calls the same chipmunk
        # functions with the same arguments directly, so the results are the same.
        self._body_cp = self.body._body
        self._ctrl_cp = self.ctrl._body

    def command(self, phi_l_radps: float, phi_r_radps: float) -> None:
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


class World:
    """The box, three robots, static obstacles and a moving truck, stepped per control tick."""

    def __init__(self, scenario: Scenario, seed: int) -> None:
        sim = scenario.sim
        if sim.physics_hz % sim.control_hz:
            raise ValueError("physics_hz must be a multiple of control_hz")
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
        self._noise = SensorNoise(scenario.noise, seed)

        self._space = pymunk.Space()
        self._space.gravity = (0.0, 0.0)
        self._space.iterations = sim.iterations
        self._space.collision_slop = sim.collision_slop_m
        # Insertion order is part of the result (notes §5): box, obstacles, robots, truck.
        self._box_body, self._box_shape = self._add_box()
        self._obstacles = [self._add_obstacle(spec) for spec in scenario.obstacles]
        self._obstacle_index: dict[pymunk.Shape, int] = {
            o.shape: i for i, o in enumerate(self._obstacles)
        }
        self._robots = self._add_robots()
        self._drives = tuple(self._robots.values())
        self._truck = self._add_truck()
        self._install_contact_callbacks()
        self._rays = _RayCaster(self._space)
        self._box_shape_cp = self._box_shape._shape  # what _RayCaster.first reports for the box
        self._watched_bodies: tuple[tuple[str, object], ...] = (
            ("box", self._box_body._body),
            *((drive.name, drive.body._body) for drive in self._drives),
            ("truck", self._truck._body),
        )  # for divergence(): chipmunk's own bodies

        sensors = scenario.sensors
        n = sensors.lidar_rays
        self._lidar_fan = _make_fan(-math.pi, 2.0 * math.pi / n, n)
        box_increment = sensors.box_fov_rad / sensors.box_rays
        self._box_fan = _make_fan(
            -sensors.box_fov_rad / 2.0 + box_increment / 2.0, box_increment, sensors.box_rays
        )
        self._box_bound_radius_m = math.hypot(scenario.box.width_m, scenario.box.depth_m) / 2.0

    # ------------------------------------------------------------------ construction

    def _add_box(self) -> tuple[pymunk.Body, pymunk.Poly]:
        spec = self.scenario.box
        size = (spec.depth_m, spec.width_m)  # heading is +x, so depth is along x
        body = pymunk.Body(spec.mass_kg, pymunk.moment_for_box(spec.mass_kg, size))
        body.position = (spec.x_m, spec.y_m)
        body.angle = spec.theta_rad
        shape = pymunk.Poly.create_box(body, size)
        shape.friction = spec.friction
        shape.elasticity = 0.0
        shape.filter = _BOX_FILTER
        shape.collision_type = _TYPE_BOX
        self._space.add(body, shape)
        self._add_ground_friction(body, size, spec.ground_mu)
        return body, shape

    def _add_ground_friction(
        self, body: pymunk.Body, size: tuple[float, float], ground_mu: float
    ) -> None:
        """Coulomb friction at a grid of support points, each carrying an equal share of m·g."""
        nx, ny = FRICTION_GRID
        depth, width = size
        per_point_n = ground_mu * body.mass * GRAVITY_MPS2 / (nx * ny)
        for i in range(nx):
            for j in range(ny):
                local = ((i + 0.5) / nx * depth - depth / 2.0, (j + 0.5) / ny * width - width / 2.0)
                joint = pymunk.PivotJoint(
                    self._space.static_body, body, body.local_to_world(local), local
                )
                joint.max_bias = 0.0
                joint.max_force = per_point_n
                self._space.add(joint)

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
        starts = self.scenario.robots
        params = self.scenario.robot
        robots: dict[str, _DiffDrive] = {}
        order = (
            (WATCHER, starts.watcher, CAT_WATCHER, _WATCHER_MASK),
            (PUSHER_LEFT, starts.pusher_l, CAT_PUSHER, _PUSHER_MASK),
            (PUSHER_RIGHT, starts.pusher_r, CAT_PUSHER, _PUSHER_MASK),
        )
        for index, (name, start, category, mask) in enumerate(order):
            # A group of its own per robot: its queries skip its own shape.
            shape_filter = pymunk.ShapeFilter(group=index + 1, categories=category, mask=mask)
            robots[name] = _DiffDrive(
                self._space, name, start, params, shape_filter, _TYPE_FIRST_ROBOT + index
            )
        return robots

    def _add_truck(self) -> pymunk.Body:
        spec = self.scenario.truck
        truck = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        truck.position = (spec.x_m, spec.y_m)
        truck.angle = spec.theta_rad
        truck.velocity = (spec.vx_mps, spec.vy_mps)
        self._space.add(truck)  # no shape: a marker that moves and that nothing touches
        return truck

    def _install_contact_callbacks(self) -> None:
        space = self._space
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

    def _on_obstacle_contact(
        self, arbiter: pymunk.Arbiter, _space: pymunk.Space, body: str
    ) -> None:
        self._obstacle_collisions += 1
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

    def set_wheels(self, robot: str, phi_l_radps: float, phi_r_radps: float) -> None:
        """Drive a robot's wheels, clamped to [0, φ̇_MAX] as the motor hardware would."""
        drive = self._drive(robot)
        left, left_violated = _clamp_wheel(phi_l_radps, drive.phi_max_radps)
        right, right_violated = _clamp_wheel(phi_r_radps, drive.phi_max_radps)
        if left_violated or right_violated:
            self._wheel_limit_violations += 1
        drive.command(left, right)

    def stop(self, robot: str) -> None:
        """Wheels to 0: the simulator's command-timeout safety, never a violation."""
        self._drive(robot).command(0.0, 0.0)

    def advance(self) -> None:
        """One control period: every physics substep, with the robots re-aimed before each."""
        step = self._space.step
        dt = self.physics_dt_s
        drives = self._drives
        for _ in range(self.substeps):
            for drive in drives:
                drive.pre_step()
            step(dt)
        self._tick += 1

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
        rays = self._lidar_candidates(px, py, body.angle, range_max)
        if rays:
            c, s = math.cos(body.angle), math.sin(body.angle)
            cast = self._rays.first
            for k in rays:
                dx = c * fan.cos[k] - s * fan.sin[k]
                dy = s * fan.cos[k] + c * fan.sin[k]
                end = (px + dx * range_max, py + dy * range_max)
                hit = cast((px, py), end, _SEES_OBSTACLES)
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
        self, px: float, py: float, heading_rad: float, range_max: float
    ) -> set[int]:
        """Rays that can hit an obstacle: those inside the angle its bounding circle subtends.

        Casting only these is exact (a polygon lies inside its bounding circle) and skips
        almost every query, since obstacles are usually out of range or small in the scan.
        """
        fan = self._lidar_fan
        n = len(fan.cos)
        rays: set[int] = set()
        for obstacle in self._obstacles:
            dx, dy = obstacle.centre_x_m - px, obstacle.centre_y_m - py
            distance = math.hypot(dx, dy)
            if distance - obstacle.bound_radius_m > range_max:
                continue
            if distance <= obstacle.bound_radius_m:
                return set(range(n))
            half = math.asin(obstacle.bound_radius_m / distance) + 1e-9
            bearing = math.atan2(dy, dx) - heading_rad
            first = math.ceil((bearing - half - fan.angle_min_rad) / fan.angle_increment_rad)
            last = math.floor((bearing + half - fan.angle_min_rad) / fan.angle_increment_rad)
            rays.update(k % n for k in range(first, last + 1))
        return rays

    def target(self, robot: str, header: Header) -> TargetSighting:
        """Range and bearing (robot frame) of the truck centre, if in range and not occluded."""
        body = self._drive(robot).body
        px, py = body.position
        tx, ty = self._truck.position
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
        bx, by = self._box_body.position
        if math.hypot(bx - px, by - py) <= ray_length + self._box_bound_radius_m:
            heading = body.angle
            c, s = math.cos(heading), math.sin(heading)
            cast, box_shape = self._rays.first, self._box_shape_cp
            for k in range(len(fan.cos)):
                dx = c * fan.cos[k] - s * fan.sin[k]
                dy = s * fan.cos[k] + c * fan.sin[k]
                end = (px + dx * ray_length, py + dy * ray_length)
                hit = cast((px, py), end, _SEES_BOX_OR_OBSTACLES)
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

    def truth(self) -> Truth:
        """Exact poses and box contacts: for the recorder and analysis, never for agents."""
        bx, by = self._box_body.position
        tx, ty = self._truck.position
        robots = [
            RobotTruth(
                name=drive.name, pose=drive.pose(), box_contact=drive.name in self._box_contacts
            )
            for drive in self._drives
        ]
        return Truth(
            self._tick,
            self.sim_time_ns,
            Pose2(x_m=bx, y_m=by, theta_rad=wrap_angle(self._box_body.angle)),
            Pose2(x_m=tx, y_m=ty, theta_rad=wrap_angle(self._truck.angle)),
            robots,
        )

    def distance_to_goal_m(self) -> float:
        """Box centre to truck centre."""
        bx, by = self._box_body.position
        tx, ty = self._truck.position
        return math.hypot(tx - bx, ty - by)

    def goal_reached(self) -> bool:
        return self.distance_to_goal_m() <= self.scenario.sim.goal_distance_m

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
