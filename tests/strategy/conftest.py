"""Shared builders for the strategy tests: the paper's robots, box and start postures."""

from __future__ import annotations

import math

from agents.strategy import PerceptionView, Point, Pose
from bus_schemas.scenario import BoxSpec, RobotParams, SensorSpec, StrategyParams
from tests.strategy.readings import mk_pose

PARAMS = StrategyParams()
ROBOT = RobotParams()
BOX = BoxSpec()
SENSORS = SensorSpec()
PHI_MAX = ROBOT.phi_max_radps  # 8 rad/s
R_WHEEL = ROBOT.wheel_radius_m  # 0.05 m
AXLE = ROBOT.axle_m  # 0.30 m
SPACING = 1.2  # the paper's pushers at y = ±0.6


def pushers_at(x_m: float, y_m: float, theta_rad: float = 0.0) -> tuple[Pose, Pose]:
    """The left and right pusher of a formation whose virtual robot is at (x, y, θ)."""
    nx, ny = -math.sin(theta_rad), math.cos(theta_rad)
    h = SPACING / 2.0
    return (
        mk_pose(x_m + h * nx, y_m + h * ny, theta_rad),
        mk_pose(x_m - h * nx, y_m - h * ny, theta_rad),
    )


def view(destination: Point | None, *points: Point) -> PerceptionView:
    return PerceptionView(destination, 0.0, 0.0, tuple(sorted(points)))
