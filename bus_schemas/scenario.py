"""Scenario files: TOML decoded into frozen Structs, unknown fields forbidden.

A scenario is addressed by name (a file shipped in ``bus_schemas/scenarios/``) or by path. A bad
file raises :class:`ScenarioError` whose message names the file, the field path and what was
expected.

Agents must not learn the obstacles or the truck from here (the paper's constraints 1 and 4):
they decode the same file through :class:`AgentView`, which has no such fields at all.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal, NamedTuple

import msgspec
from msgspec import Meta

from bus_schemas import scenario_checks
from bus_schemas.files import ConfigError, ShippedFiles
from bus_schemas.geometry import box_corners, rectangle_corners
from bus_schemas.messages import MAX_OBSTACLES, MAX_POLYGON_VERTICES
from bus_schemas.roles import (
    MAX_PUSHERS,
    ROLE_PATTERN,
    SPARE,
    WATCHER_ROLE,
    Capability,
    pusher_role,
)

# Bounds. Every field is bounded where the world gives a bound (the reasons are next to each
# field and in bus_schemas/README.md); the checks that relate several fields (placement, the
# goal, the physics step) are in bus_schemas/scenario_checks.py. Agents decode the same tables
# through AgentView, so they refuse exactly what the launcher and the simulator refuse.
Positive = Annotated[float, Meta(gt=0.0, le=1.0e6)]
NonNegative = Annotated[float, Meta(ge=0.0, le=1.0e6)]
Coordinate = Annotated[float, Meta(ge=-1.0e5, le=1.0e5)]
Angle = Annotated[float, Meta(ge=-4 * math.pi, le=4 * math.pi)]
# A length in the world (the goal radius, a sensor's reach): at most 1 km.
Length = Annotated[float, Meta(gt=0.0, le=1000.0)]
# Coefficients of friction: real surface pairs stay below about 1.5 (rubber on dry concrete is
# about 1); 2 leaves room and keeps a typing slip (60 for 0.6) out.
Friction = Annotated[float, Meta(ge=0.0, le=2.0)]
# A box or truck side: from 5 cm (smaller than any robot that could push it) to 50 m.
BodySide = Annotated[float, Meta(ge=0.05, le=50.0)]
ObstacleSide = Annotated[float, Meta(ge=0.0, le=1000.0)]  # 0: the obstacle is a polygon
Sigma = Annotated[float, Meta(ge=0.0, le=10.0)]  # a noise standard deviation in metres
SigmaAngle = Annotated[float, Meta(ge=0.0, le=math.pi)]


class Spec(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Base of every scenario table."""


class SimSpec(Spec, frozen=True, kw_only=True):
    physics_hz: Annotated[int, Meta(ge=30, le=10000)] = 240
    # 10 Hz control, as ir-sim's default step: the strategy's figures at 10, 20 and 60 Hz agree
    # within a millimetre (closed loop, every shipped scenario), and every control tick is a
    # round trip over the bus, so the rate sets how fast a distributed run can go.
    control_hz: Annotated[int, Meta(ge=1, le=1000)] = 10
    # At most a day of simulated time: a truck at its top speed (10 m/s) from the edge of the
    # coordinates (1e5 m) then stays inside the messages' ±1e6 m.
    max_time_s: Annotated[float, Meta(gt=0.0, le=86400.0)] = 180.0
    goal_distance_m: Length = 1.0  # box centre to truck centre, the paper's termination
    iterations: Annotated[int, Meta(ge=1, le=100)] = 10
    # The overlap pymunk tolerates between touching shapes: a centimetre at most, well under
    # the smallest robot radius (5 cm), or resting contacts sink visibly into each other.
    collision_slop_m: Annotated[float, Meta(ge=0.0, le=0.01)] = 0.002


class BoxSpec(Spec, frozen=True, kw_only=True):
    x_m: Coordinate = 0.0
    y_m: Coordinate = 0.0
    theta_rad: Angle = 0.0
    width_m: BodySide = 1.6  # across the direction of travel (the pushers' edge)
    depth_m: BodySide = 0.8  # along the direction of travel
    # 100 g (a shoebox) to 10 t (a loaded pallet and more): a 1e-300 kg box was accepted and
    # turned the box's pose into NaN. The physics stays finite at both ends (tests/sim).
    mass_kg: Annotated[float, Meta(ge=0.1, le=10000.0)] = 10.0
    ground_mu: Friction = 0.15
    friction: Friction = 0.5

    def corners(self) -> list[tuple[float, float]]:
        """World corners (counter-clockwise) at the start; depth along θ."""
        return box_corners(self.x_m, self.y_m, self.theta_rad, self.width_m, self.depth_m)


class TruckSpec(Spec, frozen=True, kw_only=True):
    x_m: Coordinate
    y_m: Coordinate
    theta_rad: Angle = 0.0
    vx_mps: Annotated[float, Meta(ge=-10.0, le=10.0)] = 0.0
    vy_mps: Annotated[float, Meta(ge=-10.0, le=10.0)] = 0.0
    width_m: BodySide = 2.0  # across its heading, as the box's width
    depth_m: BodySide = 4.0  # along its heading

    def corners(self) -> list[tuple[float, float]]:
        """World corners (counter-clockwise) at the start; depth along θ, as a box's."""
        return box_corners(self.x_m, self.y_m, self.theta_rad, self.width_m, self.depth_m)


class ObstacleSpec(Spec, frozen=True, kw_only=True):
    """A static obstacle: a rectangle (centre, size, angle) or a convex polygon (vertices)."""

    x_m: Coordinate = 0.0
    y_m: Coordinate = 0.0
    width_m: ObstacleSide = 0.0  # along the obstacle's own x
    height_m: ObstacleSide = 0.0  # along its own y
    theta_rad: Angle = 0.0
    # As many as WorldDescription can carry (the simulator publishes every obstacle).
    vertices: Annotated[
        list[tuple[Coordinate, Coordinate]], Meta(max_length=MAX_POLYGON_VERTICES)
    ] = []

    def polygon(self) -> list[tuple[float, float]]:
        """World-frame vertices: the given polygon, or the rectangle's corners
        (counter-clockwise from its rear right one). What the simulator builds and publishes."""
        if self.vertices:
            return [(float(x), float(y)) for x, y in self.vertices]
        return rectangle_corners(self.x_m, self.y_m, self.theta_rad, self.width_m, self.height_m)


class RobotParams(Spec, frozen=True, kw_only=True):
    # 5 cm to 2 m: a robot that can push a box and drive among obstacles (the paper's are
    # 0.15 m); 1000 m was accepted, and meant three robots on top of each other and the box.
    radius_m: Annotated[float, Meta(ge=0.05, le=2.0)] = 0.15
    mass_kg: Annotated[float, Meta(ge=0.5, le=1000.0)] = 15.0  # a toy robot to a forklift
    wheel_radius_m: Annotated[float, Meta(ge=0.005, le=1.0)] = 0.05
    # The paper's d; the wheels are on the robot, so at most its diameter (scenario_checks).
    axle_m: Annotated[float, Meta(ge=0.01, le=4.0)] = 0.30
    # The paper's φ̇_MAX. 200 rad/s is ~1900 rpm at the wheel, beyond any drive of this size;
    # scenario_checks relates the top speed r·φ̇_MAX to the physics step.
    phi_max_radps: Annotated[float, Meta(gt=0.0, le=200.0)] = 8.0
    traction_mu: Friction = 0.6
    friction: Friction = 0.5


class InitialPose(Spec, frozen=True, kw_only=True):
    x_m: Coordinate
    y_m: Coordinate
    theta_rad: Angle = 0.0


class RobotsSpec(Spec, frozen=True, kw_only=True):
    """The three fixed robots of the paper, by process name: ``[robots.watcher]`` etc."""

    watcher: InitialPose
    pusher_l: InitialPose
    pusher_r: InitialPose


# A robot's id is its process name and a key chunk (``agent/<id>/…``): as messages.Name.
RobotId = Annotated[str, Meta(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]
RoleName = Annotated[str, Meta(max_length=32, pattern=ROLE_PATTERN)]
# As many robots as the ground truth carries (messages.GroundTruth.robots).
MAX_ROBOTS = 16


class RobotSpec(Spec, frozen=True, kw_only=True):
    """One robot of ``[[robots]]``: a generic agent with capabilities, a start pose and,
    optionally, the role it holds at the start (bus_schemas/roles.py; ``spare``: none, it waits
    for a role to fall vacant). Roles are assigned at run time (agents/roles)."""

    id: RobotId
    capabilities: Annotated[list[Capability], Meta(min_length=1, max_length=2)]
    x_m: Coordinate
    y_m: Coordinate
    theta_rad: Angle = 0.0
    role: RoleName = SPARE

    @property
    def start(self) -> InitialPose:
        return InitialPose(x_m=self.x_m, y_m=self.y_m, theta_rad=self.theta_rad)


# The robots a table-form scenario (``[robots.watcher]`` …) means: the process of each name
# holds the role of that name from the start, with the capability it has today (the watcher's
# lidar and camera; the pushers' box-sensing fans).
LEGACY_TEAM: tuple[tuple[str, Capability, str], ...] = (
    ("watcher", "watch", WATCHER_ROLE),
    ("pusher_l", "push", pusher_role(1)),
    ("pusher_r", "push", pusher_role(2)),
)


class RolesSpec(Spec, frozen=True, kw_only=True):
    """The team's roles and how they are re-assigned (agents/roles)."""

    pushers: Annotated[int, Meta(ge=2, le=MAX_PUSHERS)] = 2  # k: pusher_1 … pusher_k
    # How long a role's holder may be silent (no renewal heard) before the role is auctioned
    # again. 4 s: longer than every way a robot comes back: a planned restart 2 s out (the
    # shipped pusher_restart, watcher_restart), an unplanned one (~1.0-1.4 s measured, about 2 s
    # on a loaded machine, README Reliability), a link cut of 3 s (back 0.18 s after it); short
    # enough that the team, stopped 2 s after the loss (the stale-perception and partner
    # limits), waits only 2 s more for a replacement. agents/roles/auction.py.
    grace_s: Annotated[float, Meta(gt=0.0, le=600.0)] = 4.0


RobotsAsWritten = RobotsSpec | Annotated[list[RobotSpec], Meta(max_length=MAX_ROBOTS)]


def team_of(robots: RobotsAsWritten) -> tuple[RobotSpec, ...]:
    """The robots as a list: ``[[robots]]`` as given, or the three a ``[robots.<name>]`` table
    means (LEGACY_TEAM), in the order watcher, pusher_l, pusher_r."""
    if not isinstance(robots, RobotsSpec):
        return tuple(robots)
    return tuple(
        RobotSpec(
            id=name,
            capabilities=[capability],
            x_m=pose.x_m,
            y_m=pose.y_m,
            theta_rad=pose.theta_rad,
            role=role,
        )
        for (name, capability, role), pose in zip(
            LEGACY_TEAM, (robots.watcher, robots.pusher_l, robots.pusher_r), strict=True
        )
    )


def fixed_starts(robots: RobotsAsWritten) -> RobotsSpec:
    """The start poses of the three fixed processes (what the simulator and the agents run
    today): the table itself, or from ``[[robots]]`` the robots with the ids watcher, pusher_l
    and pusher_r. Raises ValueError when the list lacks one (scenario_checks refuses such a
    file first: the processes do not run other teams yet)."""
    if isinstance(robots, RobotsSpec):
        return robots
    by_id = {robot.id: robot.start for robot in robots}
    try:
        return RobotsSpec(
            watcher=by_id["watcher"], pusher_l=by_id["pusher_l"], pusher_r=by_id["pusher_r"]
        )
    except KeyError as missing:
        raise ValueError(f"no robot with the id {missing} in `$.robots`") from None


class SensorSpec(Spec, frozen=True, kw_only=True):
    lidar_rays: Annotated[int, Meta(ge=4, le=4096)] = 72
    lidar_range_m: Length = 5.0
    # The pushers' box fan: 41 rays over 2.5 rad (143°, 3.5° apart). Its front ±30° is what
    # the contact, docking and box-lost rules read; its outer rays find where the box's face
    # ends and how it is yawed, which re-centring and re-squaring need (on by default,
    # agents/strategy/box_edge.py, pusher.py). The paper's 5 rays over 60° (box_rays = 5,
    # box_fov_rad = 1.0471976) read the front as well but cannot see either.
    box_rays: Annotated[int, Meta(ge=1, le=64)] = 41
    box_fov_rad: Annotated[float, Meta(gt=0.0, le=2 * math.pi)] = 2.5
    box_range_m: Length = 1.0
    target_range_m: Annotated[float, Meta(gt=0.0, le=1.0e5)] = 100.0  # vision sees the truck


class NoiseSpec(Spec, frozen=True, kw_only=True):
    """Gaussian sensor noise (standard deviations), drawn from the run's seed. Off by default.

    Bounded to 10 m and π rad: beyond, a reading is noise alone, and a pose off by a Gaussian
    tail of 1e6 m could no longer be published (the messages' coordinates stop at ±1e6 m).
    """

    range_sigma_m: Sigma = 0.0
    bearing_sigma_rad: SigmaAngle = 0.0
    pose_sigma_m: Sigma = 0.0
    pose_sigma_rad: SigmaAngle = 0.0


# ---------------------------------------------------------------- the floor and disturbances
# Nothing here reaches an agent (AgentView has no such tables): the strategy meets them only
# through what its sensors and wheels do. Every draw comes from the run's seed (sim/).

MAX_FLOOR_REGIONS = 256
MAX_PUSHES = 256
RegionName = Annotated[str, Meta(max_length=64, pattern=r"^[A-Za-z0-9_.-]*$")]
BoxMass = Annotated[float, Meta(ge=0.1, le=10000.0)]  # as BoxSpec.mass_kg
ComOffset = Annotated[float, Meta(ge=-25.0, le=25.0)]  # a quarter of the largest box side
# An impulse (N·s) or force (N) on the box: bounded here for absurd values; scenario_checks
# bounds the speed it gives the box (MAX_PUSH_DELTA_V_MPS).
Impulse = Annotated[float, Meta(gt=0.0, le=1.0e5)]
Force = Annotated[float, Meta(gt=0.0, le=1.0e6)]
PushSeconds = Annotated[float, Meta(gt=0.0, le=60.0)]
PushOffset = Annotated[float, Meta(ge=-25.0, le=25.0)]  # in the box frame; inside it (checks)
WheelScaleSigma = Annotated[float, Meta(ge=0.0, le=0.2)]
WheelNoiseSigma = Annotated[float, Meta(ge=0.0, le=0.3)]


class FloorRegion(Spec, frozen=True, kw_only=True):
    """A part of the floor with its own friction: a rectangle (a patch, a strip across the
    path), a disc, or a convex polygon. Where regions overlap, the later one in the file wins
    (a patch on a strip); outside every region the floor is the plain one (``box.ground_mu``,
    ``robot.traction_mu``).

    ``ground_mu`` is the box–floor coefficient there, ``traction_mu`` the wheel–floor one (the
    traction limit μ·m·g of a robot's wheels); an unset one keeps the plain floor's. Each of
    the box's support points and each wheel contact takes the coefficient of the region it is
    on, every physics step.
    """

    name: RegionName = ""
    x_m: Coordinate = 0.0
    y_m: Coordinate = 0.0
    width_m: ObstacleSide = 0.0  # a rectangle: along its own x
    height_m: ObstacleSide = 0.0  # along its own y
    theta_rad: Angle = 0.0
    radius_m: ObstacleSide = 0.0  # a disc about (x_m, y_m)
    vertices: Annotated[
        list[tuple[Coordinate, Coordinate]], Meta(max_length=MAX_POLYGON_VERTICES)
    ] = []
    ground_mu: Friction | None = None
    traction_mu: Friction | None = None

    @property
    def is_disc(self) -> bool:
        return self.radius_m > 0.0

    def polygon(self) -> list[tuple[float, float]]:
        """World-frame vertices of a rectangle or polygon region ([] for a disc)."""
        if self.vertices:
            return [(float(x), float(y)) for x, y in self.vertices]
        if self.is_disc:
            return []
        return rectangle_corners(self.x_m, self.y_m, self.theta_rad, self.width_m, self.height_m)


class BoxDraws(Spec, frozen=True, kw_only=True):
    """Box parameters drawn once per run, uniformly in ``[low, high]``, from the run's seed.

    An unset one is the box's own (``[box]``). The centre-of-mass offset is in the box's frame
    (x along its depth, the heading; y across its width) from its geometric centre; it also
    shifts the box's weight over its friction support points (the heavier side drags more).
    """

    mass_kg: tuple[BoxMass, BoxMass] | None = None
    ground_mu: tuple[Friction, Friction] | None = None
    com_x_m: tuple[ComOffset, ComOffset] | None = None
    com_y_m: tuple[ComOffset, ComOffset] | None = None


class Push(Spec, frozen=True, kw_only=True):
    """An external push on the box, from ``at_s`` on: an impulse (``impulse_ns``, all at once)
    or a force (``force_n`` for ``duration_s``), exactly one of them.

    It begins at the first control tick whose time is ``at_s`` or later. Its direction is
    ``direction_rad`` in the world frame, or in the box's frame at the push's start with
    ``frame = "box"``; it acts at the box-frame point (``x_m``, ``y_m``) from the box's
    geometric centre (default: the centre), which moves with the box. Also a fault-plan
    action (pushwatch/faults/README.md).
    """

    at_s: Annotated[float, Meta(ge=0.0, le=86400.0)]
    impulse_ns: Impulse | None = None
    force_n: Force | None = None
    duration_s: PushSeconds | None = None
    direction_rad: Angle = 0.0
    frame: Literal["world", "box"] = "world"
    x_m: PushOffset = 0.0
    y_m: PushOffset = 0.0

    @property
    def impulse_total_ns(self) -> float:
        """The impulse the push gives in all: N·s."""
        if self.impulse_ns is not None:
            return self.impulse_ns
        return (self.force_n or 0.0) * (self.duration_s or 0.0)


class WheelNoise(Spec, frozen=True, kw_only=True):
    """What reaches the ground of a commanded wheel speed φ: φ · s · (1 + n).

    ``s`` is a scale per wheel drawn once per run, 1 + N(0, ``scale_sigma``) (a worn tyre, a
    mis-calibrated motor, a wheel that slips by a steady fraction); ``n`` is drawn per wheel
    and control tick from N(0, ``noise_sigma``) (actuator noise, momentary slip). Both are
    clipped at 3σ. Seeded per robot from the run's seed; applied by the world, after the
    motor's [0, φ̇_MAX] clamp (which is what the wheel-limit count checks).
    """

    scale_sigma: WheelScaleSigma = 0.0
    noise_sigma: WheelNoiseSigma = 0.0

    @property
    def max_factor(self) -> float:
        """The largest s · (1 + n) can be."""
        return (1.0 + 3.0 * self.scale_sigma) * (1.0 + 3.0 * self.noise_sigma)


class DisturbanceSpec(Spec, frozen=True, kw_only=True):
    box: BoxDraws = BoxDraws()
    push: Annotated[list[Push], Meta(max_length=MAX_PUSHES)] = []
    wheels: WheelNoise = WheelNoise()


class StrategyParams(Spec, frozen=True, kw_only=True):
    """Everything the strategy is tuned by; see agents/strategy for what each one means."""

    turn_model: Literal["common_centre", "paper_eq13", "rigid_pivot"] = "common_centre"
    turn_radius_m: Positive = 3.0  # common-centre turn radius about the virtual robot
    # The same for Eq. (15)'s tracking turns (no obstacle to clear, so wider: at 3 m a heavy or
    # off-centre box slides outward along the pushers in a long turn; agents/strategy/wheels.py).
    track_turn_radius_m: Positive = 3.5
    delta_m: NonNegative = 0.15  # Eq. (15) band δ
    delta_p_m: NonNegative = 0.15  # Eqs. (6)-(9) band δ_P
    eta_margin_m: NonNegative = 0.2  # Eq. (10) clearance beyond the box half-width
    sweep_margin_m: NonNegative = 0.25  # turn-start clearance of the box's swept corner
    pass_margin_m: NonNegative = 0.3  # obstacle behind the pusher line by this much = passed
    watcher_standoff_m: NonNegative = 0.5  # the watcher stops this close to the destination
    map_resolution_m: Positive = 0.05
    formation_gain: NonNegative = 1.0  # box-contact heading feedback in Forward (0 = paper)
    # Re-centring (agents/strategy/pusher.py): a box whose centre a pusher's fan puts surely
    # more than recentre_offset_m to one side of the pushers' midpoint is slid back by a turn
    # of recentre_radius_m about the virtual robot toward that side (the box slides outward).
    # On by default (it needs the wide box fan, SensorSpec's default); a box spun by a push
    # at its corner is squared again first (pusher.resquare_turn). Off: the box stays where
    # pushes and turns slide it (9-15 cm, README "Re-centring").
    recentre: bool = True
    # Holds for ground nobody scanned (README "Where the map is known"): the watcher shares
    # where its lidar has scanned, the formation holds before unscanned ground and the watcher
    # scouts it. Off by default: it costs about half a composed run's speed (RTF 53 → 25 on
    # paper_static), and every shipped world delivers without it; on for worlds whose
    # obstacles the watcher's route may leave unseen (a long wall across the way).
    scan_holds: bool = False
    recentre_offset_m: NonNegative = 0.02
    recentre_radius_m: Positive = 1.5
    # A pusher stops when the newest perception / partner state is older than this (2 s at 10 Hz).
    perception_stale_ticks: Annotated[int, Meta(ge=1, le=100000)] = 20
    partner_stale_ticks: Annotated[int, Meta(ge=1, le=100000)] = 20
    # A pusher whose front fan has not seen the box for longer than this stops its wheels: it
    # has lost the box, and pushing on would only drive it away (1 s at 10 Hz; in every shipped
    # scenario the box is in view on every tick).
    box_lost_ticks: Annotated[int, Meta(ge=1, le=100000)] = 10
    # A pusher whose own pose of a tick is withheld carries its last one on by the wheel speeds
    # it commanded (agents/strategy/dead_reckoning.py) for at most this many ticks in a row,
    # then stops; 0: it stops on every such tick.
    dead_reckoning_ticks: Annotated[int, Meta(ge=0, le=100)] = 5
    # A pusher is at contact distance while it touches the box or its fan puts the box face
    # this close; one that drives for longer than box_lost_ticks away from it docks again
    # (steers to the box), and stops after 3 × box_lost_ticks (the box-lost stop).
    box_contact_gap_m: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.15


# ---------------------------------------------------------------- several teams in one world
# A scenario may list ``[[teams]]``: each team its own box, truck, robots (the ``[[robots]]``
# form) and roles, optionally its own strategy table; obstacles, floor, sim, robot hardware,
# sensors, noise and disturbances are the world's. A team's name is a key chunk: its processes'
# keys live under ``pushwatch/<run>/team/<name>/`` (bus_schemas/keys.py), so a team's agents
# run exactly the code of a one-team run on their team's keys. A scenario without ``teams`` is
# one implicit team (name ""), on the run's own prefix as always.

TeamName = Annotated[str, Meta(min_length=1, max_length=32, pattern=r"^[A-Za-z0-9_.-]+$")]
# Within a world of at most MAX_ROBOTS robots (scenario_checks counts them over every team).
MAX_TEAMS = 8
IMPLICIT_TEAM = ""  # the one team of a scenario without ``[[teams]]``


class TeamSpec(Spec, frozen=True, kw_only=True):
    """One team of ``[[teams]]``: what a one-team scenario says at its top level about its box,
    its truck and its robots. Robot ids are unique across the world (they name the bodies and
    the processes)."""

    name: TeamName
    box: BoxSpec = BoxSpec()
    truck: TruckSpec
    robots: Annotated[list[RobotSpec], Meta(min_length=1, max_length=MAX_ROBOTS)]
    roles: RolesSpec = RolesSpec()
    strategy: StrategyParams | None = None  # None: the world's ``[strategy]``


class Scenario(Spec, frozen=True, kw_only=True):
    name: Annotated[str, Meta(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    sim: SimSpec = SimSpec()
    # The one team's box, truck and robots (see .box, .truck, .team); absent in a scenario
    # with ``[[teams]]`` (scenario_checks refuses them there), required without.
    box_as_written: BoxSpec | None = msgspec.field(name="box", default=None)
    truck_as_written: TruckSpec | None = msgspec.field(name="truck", default=None)
    obstacles: Annotated[list[ObstacleSpec], Meta(max_length=MAX_OBSTACLES)] = []
    robot: RobotParams = RobotParams()
    # ``[robots.watcher]``… (the three fixed robots) or ``[[robots]]`` (a team): see .robots
    # and .team. Stored under its own name so that ``robots`` keeps meaning the fixed three.
    robots_as_written: RobotsAsWritten | None = msgspec.field(name="robots", default=None)
    roles: RolesSpec = RolesSpec()
    sensors: SensorSpec = SensorSpec()
    noise: NoiseSpec = NoiseSpec()
    floor: Annotated[list[FloorRegion], Meta(max_length=MAX_FLOOR_REGIONS)] = []
    disturbances: DisturbanceSpec = DisturbanceSpec()
    strategy: StrategyParams = StrategyParams()
    teams: Annotated[list[TeamSpec], Meta(max_length=MAX_TEAMS)] = []

    @property
    def box(self) -> BoxSpec:
        """The one team's box (``[box]``, or the default box)."""
        return BoxSpec() if self.box_as_written is None else self.box_as_written

    @property
    def truck(self) -> TruckSpec:
        """The one team's truck. A scenario with ``[[teams]]`` has none of its own: ask
        :meth:`team_worlds` (ValueError here; scenario_checks refuses a one-team file
        without one)."""
        if self.truck_as_written is None:
            raise ValueError("the scenario has no `$.truck` (a team's is in `$.teams`)")
        return self.truck_as_written

    @property
    def robots(self) -> RobotsSpec:
        """The start poses of the watcher, pusher_l and pusher_r processes (fixed_starts)."""
        return fixed_starts(_written_robots(self.robots_as_written))

    @property
    def team(self) -> tuple[RobotSpec, ...]:
        """Every robot with its capabilities, start pose and initial role (team_of)."""
        return team_of(_written_robots(self.robots_as_written))

    def team_worlds(self) -> tuple[TeamWorld, ...]:
        """The world as each team's processes see it, in the file's order: a one-team
        scenario of the team's box, truck, robots, roles and strategy in the shared world
        (obstacles, floor, sim, sensors). A scenario without ``[[teams]]`` is its own one
        team, named IMPLICIT_TEAM."""
        if not self.teams:
            return (TeamWorld(IMPLICIT_TEAM, self),)
        return tuple(TeamWorld(team.name, self._as_team(team)) for team in self.teams)

    def _as_team(self, team: TeamSpec) -> Scenario:
        return msgspec.structs.replace(
            self,
            box_as_written=team.box,
            truck_as_written=team.truck,
            robots_as_written=list(team.robots),
            roles=team.roles,
            strategy=self.strategy if team.strategy is None else team.strategy,
            teams=[],
        )

    def world_team(self) -> tuple[RobotSpec, ...]:
        """Every robot of the world, team after team (ids are unique across it)."""
        return tuple(robot for world in self.team_worlds() for robot in world.scenario.team)

    @property
    def disturbed(self) -> bool:
        """Whether the world has anything that no agent commands: floor regions, drawn box
        parameters, pushes or wheel noise."""
        return bool(self.floor) or self.disturbances != DisturbanceSpec()


class TeamWorld(NamedTuple):
    """One team of a scenario and the world as its processes see it (Scenario.team_worlds)."""

    name: str  # the key chunk of its prefix; IMPLICIT_TEAM for a scenario without teams
    scenario: Scenario


def _written_robots(robots: RobotsAsWritten | None) -> RobotsAsWritten:
    if robots is None:
        raise ValueError("the scenario has no `$.robots` (a team's are in `$.teams`)")
    return robots


class AgentTeamView(msgspec.Struct, frozen=True, kw_only=True):
    """What an agent may read of one team of ``[[teams]]``: as AgentView, no truck."""

    name: str
    box: BoxSpec = BoxSpec()
    robots: list[RobotSpec]
    roles: RolesSpec = RolesSpec()
    strategy: StrategyParams | None = None


class AgentView(msgspec.Struct, frozen=True, kw_only=True):
    """What an agent may read of a scenario: its own hardware, the start postures, the box size.

    Unknown top-level tables (the world) are skipped, not decoded: agents never see them.
    The full file is validated by the launcher and the simulator with :class:`Scenario`.
    """

    name: str
    box: BoxSpec = BoxSpec()
    robot: RobotParams = RobotParams()
    robots_as_written: RobotsAsWritten | None = msgspec.field(name="robots", default=None)
    roles: RolesSpec = RolesSpec()
    sensors: SensorSpec = SensorSpec()
    # The sensors' noise figures, as on a data sheet: the planner sizes its allowance for the
    # map's noisy edges from them (agents/strategy/mapping.map_allowance_m).
    noise: NoiseSpec = NoiseSpec()
    strategy: StrategyParams = StrategyParams()
    sim: SimSpec = SimSpec()
    teams: list[AgentTeamView] = []

    @property
    def robots(self) -> RobotsSpec:
        return fixed_starts(_written_robots(self.robots_as_written))

    @property
    def team(self) -> tuple[RobotSpec, ...]:
        return team_of(_written_robots(self.robots_as_written))

    def for_robot(self, robot_id: str) -> tuple[str, AgentView]:
        """The team of robot ``robot_id`` (its name; IMPLICIT_TEAM without ``[[teams]]``) and
        the view of its team alone: what a one-team scenario of that team would show. The
        view of a scenario without teams is itself; a robot in no team: ValueError."""
        if not self.teams:
            return IMPLICIT_TEAM, self
        for team in self.teams:
            if any(robot.id == robot_id for robot in team.robots):
                return team.name, msgspec.structs.replace(
                    self,
                    box=team.box,
                    robots_as_written=list(team.robots),
                    roles=team.roles,
                    strategy=self.strategy if team.strategy is None else team.strategy,
                    teams=[],
                )
        raise ValueError(f"no team of `$.teams` has a robot with the id {robot_id!r}")


class ScenarioError(ConfigError):
    """A scenario that cannot be used; the message is one line meant for the user."""


SHIPPED = ShippedFiles("bus_schemas", "scenarios", "scenario", ScenarioError)


def builtin_names() -> list[str]:
    return SHIPPED.names()


def one_team_names() -> list[str]:
    """The shipped scenarios without ``[[teams]]``: what the tools built for one team (the
    one-process harness, the robustness matrix, the replanning sweep) iterate over."""
    return [name for name in SHIPPED.names() if not load(name).teams]


def resolve(name_or_path: str) -> Path:
    """A shipped scenario by name, or a file by path."""
    return SHIPPED.resolve(name_or_path)


def load(name_or_path: str) -> Scenario:
    raw, source = SHIPPED.read(name_or_path)
    return checked(SHIPPED.decode(raw, source, Scenario), source)


def loads(text: str, source: str) -> Scenario:
    """A scenario from TOML text (e.g. the copy a recording carries); ``source`` names it."""
    return checked(SHIPPED.decode(text.encode(), source, Scenario), source)


def loads_as_recorded(text: str, source: str) -> tuple[Scenario, str | None]:
    """A scenario a recording carries, decoded as strictly as any (field bounds, unknown
    fields), but with the checks that relate fields reported, not raised: ``(scenario,
    problem)``. A world recorded before a check was added is still the world that ran, and
    re-simulating it is how one sees what the check would have caught."""
    scenario = SHIPPED.decode(text.encode(), source, Scenario)
    problem = scenario_checks.first_problem(scenario)
    return scenario, None if problem is None else f"{source}: {problem}"


def load_agent_view(name_or_path: str) -> AgentView:
    return SHIPPED.decode(*SHIPPED.read(name_or_path), AgentView)


def loads_agent_view(text: str, source: str) -> AgentView:
    return SHIPPED.decode(text.encode(), source, AgentView)


def checked(scenario: Scenario, source: str) -> Scenario:
    """``scenario`` if its fields agree with each other and its world can be right
    (bus_schemas/scenario_checks.py); else a ScenarioError naming ``source`` and the field.

    ``load`` and ``loads`` call it; a Scenario built in code (``msgspec.convert``) is not
    checked until it is passed here.
    """
    problem = scenario_checks.first_problem(scenario)
    if problem is not None:
        raise ScenarioError(f"{source}: {problem}")
    return scenario
