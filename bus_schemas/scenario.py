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
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from bus_schemas.files import ConfigError, ShippedFiles
from bus_schemas.geometry import rectangle_corners

Positive = Annotated[float, Meta(gt=0.0, le=1.0e6)]
NonNegative = Annotated[float, Meta(ge=0.0, le=1.0e6)]
Coordinate = Annotated[float, Meta(ge=-1.0e5, le=1.0e5)]
Angle = Annotated[float, Meta(ge=-4 * math.pi, le=4 * math.pi)]


class Spec(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Base of every scenario table."""


class SimSpec(Spec, frozen=True, kw_only=True):
    physics_hz: Annotated[int, Meta(ge=30, le=10000)] = 240
    # 10 Hz control, as ir-sim's default step: the strategy's figures at 10, 20 and 60 Hz agree
    # within a millimetre (closed loop, every shipped scenario), and every control tick is a
    # round trip over the bus, so the rate sets how fast a distributed run can go.
    control_hz: Annotated[int, Meta(ge=1, le=1000)] = 10
    max_time_s: Positive = 180.0
    goal_distance_m: Positive = 1.0  # box centre to truck centre, the paper's termination
    iterations: Annotated[int, Meta(ge=1, le=100)] = 10
    collision_slop_m: NonNegative = 0.002


class BoxSpec(Spec, frozen=True, kw_only=True):
    x_m: Coordinate = 0.0
    y_m: Coordinate = 0.0
    theta_rad: Angle = 0.0
    width_m: Positive = 1.6  # across the direction of travel (the pushers' edge)
    depth_m: Positive = 0.8  # along the direction of travel
    mass_kg: Positive = 10.0
    ground_mu: NonNegative = 0.15
    friction: NonNegative = 0.5


class TruckSpec(Spec, frozen=True, kw_only=True):
    x_m: Coordinate
    y_m: Coordinate
    theta_rad: Angle = 0.0
    vx_mps: Annotated[float, Meta(ge=-10.0, le=10.0)] = 0.0
    vy_mps: Annotated[float, Meta(ge=-10.0, le=10.0)] = 0.0
    width_m: Positive = 2.0
    depth_m: Positive = 4.0


class ObstacleSpec(Spec, frozen=True, kw_only=True):
    """A static obstacle: a rectangle (centre, size, angle) or a convex polygon (vertices)."""

    x_m: Coordinate = 0.0
    y_m: Coordinate = 0.0
    width_m: NonNegative = 0.0  # along the obstacle's own x
    height_m: NonNegative = 0.0  # along its own y
    theta_rad: Angle = 0.0
    vertices: list[tuple[Coordinate, Coordinate]] = []

    def polygon(self) -> list[tuple[float, float]]:
        """World-frame vertices: the given polygon, or the rectangle's corners
        (counter-clockwise from its rear right one). What the simulator builds and publishes."""
        if self.vertices:
            return [(float(x), float(y)) for x, y in self.vertices]
        return rectangle_corners(self.x_m, self.y_m, self.theta_rad, self.width_m, self.height_m)


class RobotParams(Spec, frozen=True, kw_only=True):
    radius_m: Positive = 0.15
    mass_kg: Positive = 15.0
    wheel_radius_m: Positive = 0.05
    axle_m: Positive = 0.30  # distance between the drive wheels (the paper's d)
    phi_max_radps: Positive = 8.0  # the paper's φ̇_MAX
    traction_mu: NonNegative = 0.6
    friction: NonNegative = 0.5


class InitialPose(Spec, frozen=True, kw_only=True):
    x_m: Coordinate
    y_m: Coordinate
    theta_rad: Angle = 0.0


class RobotsSpec(Spec, frozen=True, kw_only=True):
    watcher: InitialPose
    pusher_l: InitialPose
    pusher_r: InitialPose


class SensorSpec(Spec, frozen=True, kw_only=True):
    lidar_rays: Annotated[int, Meta(ge=4, le=4096)] = 72
    lidar_range_m: Positive = 5.0
    box_rays: Annotated[int, Meta(ge=1, le=64)] = 5
    box_fov_rad: Annotated[float, Meta(gt=0.0, le=2 * math.pi)] = math.pi / 3
    box_range_m: Positive = 1.0
    target_range_m: Positive = 100.0  # the watcher's vision sees the truck up to here


class NoiseSpec(Spec, frozen=True, kw_only=True):
    """Gaussian sensor noise (standard deviations), drawn from the run's seed. Off by default."""

    range_sigma_m: NonNegative = 0.0
    bearing_sigma_rad: NonNegative = 0.0
    pose_sigma_m: NonNegative = 0.0
    pose_sigma_rad: NonNegative = 0.0


class StrategyParams(Spec, frozen=True, kw_only=True):
    """Everything the strategy is tuned by; see agents/strategy for what each one means."""

    turn_model: Literal["common_centre", "paper_eq13", "rigid_pivot"] = "common_centre"
    turn_radius_m: Positive = 3.0  # common-centre turn radius about the virtual robot
    delta_m: NonNegative = 0.15  # Eq. (15) band δ
    delta_p_m: NonNegative = 0.15  # Eqs. (6)-(9) band δ_P
    eta_margin_m: NonNegative = 0.2  # Eq. (10) clearance beyond the box half-width
    sweep_margin_m: NonNegative = 0.25  # turn-start clearance of the box's swept corner
    pass_margin_m: NonNegative = 0.3  # obstacle behind the pusher line by this much = passed
    watcher_standoff_m: NonNegative = 0.5  # the watcher stops this close to the destination
    map_resolution_m: Positive = 0.05
    formation_gain: NonNegative = 1.0  # box-contact heading feedback in Forward (0 = paper)
    # A pusher stops when the newest perception / partner state is older than this (2 s at 10 Hz).
    perception_stale_ticks: Annotated[int, Meta(ge=1, le=100000)] = 20
    partner_stale_ticks: Annotated[int, Meta(ge=1, le=100000)] = 20
    # A pusher whose front fan has not seen the box for longer than this stops its wheels: it
    # has lost the box, and pushing on would only drive it away (1 s at 10 Hz; in every shipped
    # scenario the box is in view on every tick).
    box_lost_ticks: Annotated[int, Meta(ge=1, le=100000)] = 10


class Scenario(Spec, frozen=True, kw_only=True):
    name: Annotated[str, Meta(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    sim: SimSpec = SimSpec()
    box: BoxSpec = BoxSpec()
    truck: TruckSpec
    obstacles: list[ObstacleSpec] = []
    robot: RobotParams = RobotParams()
    robots: RobotsSpec
    sensors: SensorSpec = SensorSpec()
    noise: NoiseSpec = NoiseSpec()
    strategy: StrategyParams = StrategyParams()


class AgentView(msgspec.Struct, frozen=True, kw_only=True):
    """What an agent may read of a scenario: its own hardware, the start postures, the box size.

    Unknown top-level tables (the world) are skipped, not decoded: agents never see them.
    The full file is validated by the launcher and the simulator with :class:`Scenario`.
    """

    name: str
    box: BoxSpec = BoxSpec()
    robot: RobotParams = RobotParams()
    robots: RobotsSpec
    sensors: SensorSpec = SensorSpec()
    strategy: StrategyParams = StrategyParams()
    sim: SimSpec = SimSpec()


class ScenarioError(ConfigError):
    """A scenario that cannot be used; the message is one line meant for the user."""


SHIPPED = ShippedFiles("bus_schemas", "scenarios", "scenario", ScenarioError)


def builtin_names() -> list[str]:
    return SHIPPED.names()


def resolve(name_or_path: str) -> Path:
    """A shipped scenario by name, or a file by path."""
    return SHIPPED.resolve(name_or_path)


def load(name_or_path: str) -> Scenario:
    raw, source = SHIPPED.read(name_or_path)
    return _checked(SHIPPED.decode(raw, source, Scenario), source)


def loads(text: str, source: str) -> Scenario:
    """A scenario from TOML text (e.g. the copy a recording carries); ``source`` names it."""
    return _checked(SHIPPED.decode(text.encode(), source, Scenario), source)


def load_agent_view(name_or_path: str) -> AgentView:
    return SHIPPED.decode(*SHIPPED.read(name_or_path), AgentView)


def loads_agent_view(text: str, source: str) -> AgentView:
    return SHIPPED.decode(text.encode(), source, AgentView)


def _checked(scenario: Scenario, source: str) -> Scenario:
    _check_consistency(Path(source), scenario)
    return scenario


def _check_consistency(path: Path, scenario: Scenario) -> None:
    """Checks that span fields: msgspec validates each field, these relate several."""
    if scenario.sim.physics_hz % scenario.sim.control_hz:
        raise ScenarioError(
            f"{path}: `$.sim.physics_hz` ({scenario.sim.physics_hz}) must be a multiple of "
            f"`$.sim.control_hz` ({scenario.sim.control_hz})"
        )
    for i, obstacle in enumerate(scenario.obstacles):
        has_rect = obstacle.width_m > 0 and obstacle.height_m > 0
        has_poly = len(obstacle.vertices) >= 3
        if has_rect == has_poly:
            raise ScenarioError(
                f"{path}: `$.obstacles[{i}]` needs either width_m and height_m > 0 "
                f"or at least 3 vertices (not both)"
            )
        if has_poly and not _is_convex_polygon(obstacle.vertices):
            raise ScenarioError(
                f"{path}: `$.obstacles[{i}].vertices` must list a convex polygon with non-zero "
                f"area, vertex after vertex around it"
            )


def _is_convex_polygon(vertices: list[tuple[float, float]]) -> bool:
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
