"""Every message that crosses the bus: frozen, keyword-only msgspec Structs with units in names.

Stamps are *simulation* time in integer nanoseconds, never wall time, so that a lockstep run's
payloads are identical from one run to the next. Wall time appears only in the recorder's
``log_time``. Every message starts with the same :class:`Header`; its ``seq`` counts per
publisher (one key), which is how the recorder detects a lost message.
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from bus_schemas.roles import ROLE_PATTERN

# Finite, bounded numbers: a decoder built from these rejects NaN/inf (JSON has neither) and
# absurd magnitudes, so nothing out of range ever reaches the strategy or the physics.
METRES_MAX = 1.0e6  # no coordinate on the bus is further out than this
Metres = Annotated[float, Meta(ge=-METRES_MAX, le=METRES_MAX)]
Range = Annotated[float, Meta(ge=0.0, le=1.0e6)]
Angle = Annotated[float, Meta(ge=-1.0e3, le=1.0e3)]
Speed = Annotated[float, Meta(ge=-1.0e4, le=1.0e4)]
Count = Annotated[int, Meta(ge=0, le=2**53)]  # exact in any JSON reader (IEEE doubles)
Name = Annotated[str, Meta(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]
Text = Annotated[str, Meta(max_length=4096)]
ModeName = Annotated[str, Meta(max_length=32)]

MAX_RAYS = 4096
MAX_POINTS = 20000
MAX_OBSTACLES = 1024  # a WorldDescription's polygons, hence a scenario's obstacles
MAX_POLYGON_VERTICES = 1024
# The coverage runs a perception carries: 12 bytes or so each on the wire (``[j,i,n]``), so at
# most ~200 KB; a 60 m × 60 m area scanned at 0.25 m cells is a few hundred runs.
MAX_COVERAGE_RUNS = 16384
CellIndex = Annotated[int, Meta(ge=-(2**31), le=2**31 - 1)]


class Struct(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Base of every message and sub-structure."""


class Header(Struct, frozen=True, kw_only=True):
    sender: Name
    seq: Count
    tick: Count
    stamp_ns: Count


class Message(Struct, frozen=True, kw_only=True):
    """Base of every message on the bus: each one starts with the header."""

    header: Header


class Point(Struct, frozen=True, kw_only=True, order=True):
    """A planar point. Also the strategy's point (agents.strategy.geometry): the perception's
    obstacle points go from the wire to the strategy as decoded. ``order``: points sort like
    (x_m, y_m) tuples, by x then y, as the strategy's sorted point sequences need."""

    x_m: Metres
    y_m: Metres


class Pose2(Struct, frozen=True, kw_only=True):
    x_m: Metres
    y_m: Metres
    theta_rad: Angle


class ClockTick(Message, frozen=True, kw_only=True):
    """Published by the simulator after all sensor data of ``tick`` is out."""

    sim_time_ns: Count
    control_period_ns: Count
    clock: Literal["lockstep", "realtime"]


class RobotPose(Message, frozen=True, kw_only=True):
    """A robot's own pose (odometry / localisation), as its own sensors would report it."""

    robot: Name
    pose: Pose2


class LidarScan(Message, frozen=True, kw_only=True):
    """The watcher's range sensor: rays counter-clockwise from ``angle_min_rad`` (robot frame).

    A ray that hits nothing reports ``range_max_m``.
    """

    robot: Name
    angle_min_rad: Angle
    angle_increment_rad: Angle
    range_max_m: Range
    ranges_m: Annotated[list[Range], Meta(max_length=MAX_RAYS)]


class TargetSighting(Message, frozen=True, kw_only=True):
    """The watcher's vision of the target truck, in the watcher's frame."""

    robot: Name
    visible: bool
    range_m: Range
    bearing_rad: Angle


class BoxSensing(Message, frozen=True, kw_only=True):
    """A pusher's local box sensing: a short front fan of rays that see only the box."""

    robot: Name
    angle_min_rad: Angle
    angle_increment_rad: Angle
    range_max_m: Range
    # Distance from the robot's *surface* to the box along each ray; range_max_m = no box.
    ranges_m: Annotated[list[Range], Meta(max_length=MAX_RAYS)]
    in_contact: bool


class CoverageRun(Struct, frozen=True, kw_only=True, array_like=True):
    """Cells ``first_column`` … ``first_column + cells - 1`` of grid row ``row`` were scanned.
    On the wire an array ``[row, first_column, cells]``: a perception carries hundreds."""

    row: CellIndex
    first_column: CellIndex
    cells: Annotated[int, Meta(ge=1, le=2**31)]


class Coverage(Struct, frozen=True, kw_only=True):
    """The ground the watcher's lidar has covered (agents/strategy/coverage.py): cell (i, j) is
    [i·cell_m, (i+1)·cell_m) × [j·cell_m, (j+1)·cell_m) of the world frame; a cell in no run
    is ground nobody scanned, whatever the obstacle points say."""

    cell_m: Annotated[float, Meta(gt=0.0, le=100.0)]
    runs: Annotated[tuple[CoverageRun, ...], Meta(max_length=MAX_COVERAGE_RUNS)]


class Perception(Message, frozen=True, kw_only=True, omit_defaults=True):
    """What the watcher shares: the destination, the obstacle points it has mapped (world)
    and the ground its lidar has covered. (``omit_defaults``: a perception that says nothing
    of its coverage is the bytes it was before coverage existed; every other field is
    required.)"""

    destination_valid: bool
    destination: Point
    destination_vx_mps: Speed
    destination_vy_mps: Speed
    # A tuple (on the wire an array, as a list is): decoded, it is what the strategy takes.
    obstacle_points: Annotated[tuple[Point, ...], Meta(max_length=MAX_POINTS)]
    map_resolution_m: Range
    # None: the sender says nothing of where it scanned (recordings made before issue 12); a
    # receiver then treats the map as it always did, as the whole truth.
    coverage: Coverage | None = None


class WheelCommand(Message, frozen=True, kw_only=True):
    robot: Name
    phi_l_radps: Speed
    phi_r_radps: Speed


class AgentState(Message, frozen=True, kw_only=True):
    """A robot agent's own view of itself: pose it acts on and the mode it is in."""

    robot: Name
    pose: Pose2
    pose_tick: Count
    mode: ModeName
    perception_tick: int  # tick of the perception in use, -1 if none yet
    # A pusher's perceptions by the watcher's tick, up to the state's tick - 1: the newest it
    # holds (-1: none) and, bit i of the mask, whether it holds newest - 1 - i (i < 32). Both
    # pushers decide from the newest tick both announced (agents/strategy/agreement.py).
    # Defaults: the watcher's state, and recordings made before these fields.
    held_perception_tick: Annotated[int, Meta(ge=-1, le=2**53)] = -1
    held_perception_mask: Annotated[int, Meta(ge=0, le=2**32 - 1)] = 0
    # False: the agent has read no pose of its own since it joined (every one lost so far);
    # ``pose`` is then its start posture and ``pose_tick`` 0, placeholders nobody acts on. The
    # state still leaves, because the partner waits for it (and its announcement).
    has_pose: bool = True
    # A pusher whose formation holds for ground nobody scanned (mode wait_scan): the nearest
    # such point it holds for, which the watcher scouts first (agents/strategy/scouting.py).
    # None otherwise, and in recordings made before issue 12.
    scout_request: Point | None = None


class RobotTruth(Struct, frozen=True, kw_only=True):
    name: Name
    pose: Pose2
    box_contact: bool


class GroundTruth(Message, frozen=True, kw_only=True, omit_defaults=True):
    """The world as it is. For the recorder and offline analysis only: no agent reads it."""

    sim_time_ns: Count
    box: Pose2
    truck: Pose2
    robots: Annotated[list[RobotTruth], Meta(max_length=16)]
    deviation_m: Range
    distance_to_goal_m: Range
    # Robots lost for good whose role went to another robot: taken out of the world (their
    # pose in ``robots`` stays where they were). Left out while empty (omit_defaults), so the
    # payloads of runs without are what they always were.
    carried_off: Annotated[list[Name], Meta(max_length=16)] = []


class PushRecord(Struct, frozen=True, kw_only=True):
    """A push on the box as the world applied it: its whole impulse in the world frame (a
    force's is force × duration), for how long, and where it acted at its start."""

    source: Name  # "scenario", or the fault plan rule's name
    impulse_x_ns: Speed  # N·s
    impulse_y_ns: Speed
    duration_s: Range  # 0: an impulse, all at once
    point: Point


class RobotFloor(Struct, frozen=True, kw_only=True):
    name: Name
    traction_mu: Range  # wheel–floor coefficient under the robot now (mean of its wheels)
    wheel_scale_l: Range  # the per-run scale of each wheel's speed over the ground (1: none)
    wheel_scale_r: Range


class Disturbance(Message, frozen=True, kw_only=True):
    """What the world does to the run that no agent commands, for the recorder and analysis
    only (like GroundTruth). Published by the simulator on ``truth/disturbance`` in a run with
    any disturbance (floor regions, drawn box parameters, pushes, wheel noise): at tick 0, and
    at every tick where it changes — the friction under the box or a robot, or pushes begin.
    """

    sim_time_ns: Count
    box_mass_kg: Range  # as drawn for the run
    box_com_x_m: Metres  # centre of mass, box frame, from the geometric centre
    box_com_y_m: Metres
    box_ground_mu: Range  # box–floor coefficient now, weighted by the weight on each point
    robots: Annotated[list[RobotFloor], Meta(max_length=16)]
    pushes: Annotated[list[PushRecord], Meta(max_length=256)]  # those that begin at this tick


class Polygon(Struct, frozen=True, kw_only=True):
    vertices: Annotated[list[Point], Meta(max_length=MAX_POLYGON_VERTICES)]


# A role on the wire (bus_schemas/roles.py): the watcher, pusher_<i>, or spare.
RoleName = Annotated[str, Meta(max_length=32, pattern=ROLE_PATTERN)]


class TeamMember(Struct, frozen=True, kw_only=True):
    """A robot of the run's team and the role it starts in (the scenario's)."""

    id: Name
    role: RoleName


class WorldDescription(Message, frozen=True, kw_only=True):
    """The static world (published once at start, for recorders and viewers only)."""

    scenario: Name
    obstacles: Annotated[list[Polygon], Meta(max_length=MAX_OBSTACLES)]
    box_width_m: Range
    box_depth_m: Range
    truck_width_m: Range
    truck_depth_m: Range
    robot_radius_m: Range
    goal_distance_m: Range
    phi_max_radps: Range
    control_period_ns: Count
    # Every robot and its start role, in the scenario's order: a viewer that was not told the
    # scenario draws the team from it (pushwatch/viz/scene.py). Empty: from before it said so.
    team: Annotated[list[TeamMember], Meta(max_length=16)] = []


class Event(Message, frozen=True, kw_only=True):
    """Something worth a mark on the timeline: start, collision, fault injected, agent lost, end."""

    kind: Name
    source: Name
    detail: Text


class RunSummary(Message, frozen=True, kw_only=True):
    """The simulator's verdict, published once when the run ends."""

    success: bool
    reason: Text
    scenario: Name
    sim_time_s: Range
    final_distance_m: Range
    mean_deviation_m: Range
    max_deviation_m: Range
    obstacle_collisions: Count
    wheel_limit_violations: Count
    ticks: Count
    seed: int
    clock: Literal["lockstep", "realtime"]
    deterministic: bool
    rejected_messages: Count = 0  # inbound messages the simulator refused (invalid, not theirs)
    # The smallest gap between the box and any obstacle over the run (0: touched); None in a
    # world without obstacles.
    min_clearance_m: Range | None = None
    # The longest distance a pusher drove while more than 0.3 m from the box (sim/metrics.py):
    # a pusher that has lost the box must stop, not push on without it.
    max_drive_without_box_m: Range = 0.0


# ---------------------------------------------------------------- roles (agents/roles)
# Role allocation by auction (MURDOCH-style, Gerkey & Matarić 2002): a robot that finds a role
# vacant announces it, free robots bid a cost, the announcer awards, the holder renews every
# tick. Every step is stamped with ticks, so every robot decides the same from the same
# messages. Roles are named as in bus_schemas/roles.py.
MAX_ROLES = 16  # a team's roles (at most 8 pushers and the watcher) with room


class RoleStation(Struct, frozen=True, kw_only=True):
    """Where a vacant role is done from: its last holder's last pose, or for a role nobody
    held yet the station the scenario's formation puts it at (agents/roles/stations.py)."""

    role: RoleName
    station: Pose2


class RoleAnnounce(Message, frozen=True, kw_only=True):
    """An auction for vacant roles, opened by ``header.sender`` at ``auction_tick``; bids are
    taken until ``close_tick``, when the announcer awards. Of two auctions for one role the one
    with the smaller (auction_tick, announcer) goes on; the other announcer drops the role."""

    auction_tick: Count
    close_tick: Count
    stations: Annotated[list[RoleStation], Meta(min_length=1, max_length=MAX_ROLES)]


class RoleCost(Struct, frozen=True, kw_only=True):
    role: RoleName
    cost_m: Range  # fitness as metres of driving: lower is better (agents/roles/fitness.py)


class RoleBid(Message, frozen=True, kw_only=True):
    """A free robot's bid in the auction ``(announcer, auction_tick)``: its cost for each
    announced role it is able to hold, from its own pose."""

    robot: Name
    announcer: Name
    auction_tick: Count
    costs: Annotated[list[RoleCost], Meta(max_length=MAX_ROLES)]


class RoleGrant(Struct, frozen=True, kw_only=True):
    role: RoleName
    robot: Name


class RoleAward(Message, frozen=True, kw_only=True):
    """The announcer's award at ``award_tick`` (its auction's close): each role to the bidder
    of least cost (ties: the lower robot id), the roles in the order vacancies are filled."""

    announcer: Name
    auction_tick: Count
    award_tick: Count
    grants: Annotated[list[RoleGrant], Meta(max_length=MAX_ROLES)]


class RoleRenewal(Message, frozen=True, kw_only=True):
    """Every robot, every tick: the role it acts in (``spare``: none) and its claim to it —
    ``claim_tick``, the award tick it holds the role by (0: from the scenario's start). Of two
    claims to one role the smaller (claim_tick, robot) stands; the other holder steps down."""

    robot: Name
    role: RoleName
    claim_tick: Count
    pose: Pose2  # the robot's newest own pose: a vacated role's station


MESSAGE_TYPES: tuple[type[Message], ...] = (
    ClockTick,
    RobotPose,
    LidarScan,
    TargetSighting,
    BoxSensing,
    Perception,
    WheelCommand,
    AgentState,
    GroundTruth,
    WorldDescription,
    Event,
    RunSummary,
    Disturbance,
    RoleAnnounce,
    RoleBid,
    RoleAward,
    RoleRenewal,
)
