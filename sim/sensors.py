"""What the simulated sensors return, and their noise. Pure Python: no pymunk here.

The readings are NamedTuples (cheap to build at every control tick, hashable, immutable) with the
unit in every field name. Angles are wrapped to [-π, π) so that they stay bounded however many
turns a robot makes.

Noise is Gaussian, with the scenario's standard deviations, drawn from random streams that the
World owns. Each (robot, sensor) pair has its own stream, seeded from the run's seed and the
pair's name, so whether and how often one sensor is read never shifts another's noise. With a
zero sigma a reading is exact and its stream is never drawn from.
"""

from __future__ import annotations

import random
from typing import NamedTuple

from bus_schemas.geometry import wrap_angle
from bus_schemas.scenario import NoiseSpec


class PoseReading(NamedTuple):
    """A planar pose in the world frame; theta is the heading, counter-clockwise from +x."""

    x_m: float
    y_m: float
    theta_rad: float


class LidarReading(NamedTuple):
    """Ranges counter-clockwise from ``angle_min_rad`` (robot frame); no return = range_max_m."""

    angle_min_rad: float
    angle_increment_rad: float
    range_max_m: float
    ranges_m: tuple[float, ...]


class TargetReading(NamedTuple):
    """The truck centre in the watcher frame. Range and bearing are 0.0 when not visible."""

    visible: bool
    range_m: float
    bearing_rad: float


class BoxReading(NamedTuple):
    """A pusher's front fan: distance from the robot's surface to the box along each ray.

    A ray that sees no box (nothing there, or an obstacle in front of it) reads ``range_max_m``.
    """

    angle_min_rad: float
    angle_increment_rad: float
    range_max_m: float
    ranges_m: tuple[float, ...]
    in_contact: bool


class RobotTruth(NamedTuple):
    name: str
    pose: PoseReading
    box_contact: bool


class Truth(NamedTuple):
    """The world as it is, exact. For the recorder and analysis only: no agent may read it."""

    tick: int
    sim_time_ns: int
    box: PoseReading
    truck: PoseReading
    robots: tuple[RobotTruth, ...]


class SensorNoise:
    """Seeded Gaussian noise, one independent stream per (robot, sensor)."""

    def __init__(self, spec: NoiseSpec, seed: int) -> None:
        self.spec = spec
        self._seed = seed
        self._streams: dict[tuple[str, str], random.Random] = {}

    def stream(self, robot: str, sensor: str) -> random.Random:
        key = (robot, sensor)
        rng = self._streams.get(key)
        if rng is None:
            # A str seed is hashed with SHA-512 by random.seed (version 2): the same in every
            # process and independent of PYTHONHASHSEED.
            rng = random.Random(f"pushwatch/{self._seed}/{robot}/{sensor}")
            self._streams[key] = rng
        return rng

    def pose(self, robot: str, x_m: float, y_m: float, theta_rad: float) -> PoseReading:
        sigma_m, sigma_rad = self.spec.pose_sigma_m, self.spec.pose_sigma_rad
        if sigma_m > 0.0:
            rng = self.stream(robot, "pose")
            x_m += rng.gauss(0.0, sigma_m)
            y_m += rng.gauss(0.0, sigma_m)
        if sigma_rad > 0.0:
            theta_rad += self.stream(robot, "pose_heading").gauss(0.0, sigma_rad)
        return PoseReading(x_m, y_m, wrap_angle(theta_rad))

    def ranges(self, robot: str, sensor: str, ranges_m: list[float], range_max_m: float) -> None:
        """Perturbs, in place, every ray that returned something (< range_max_m).

        A noisy return beyond the range limit reads as no return, as a real range finder's would.
        """
        sigma = self.spec.range_sigma_m
        if sigma <= 0.0:
            return
        gauss = self.stream(robot, sensor).gauss
        for i, r in enumerate(ranges_m):
            if r < range_max_m:
                ranges_m[i] = min(max(r + gauss(0.0, sigma), 0.0), range_max_m)

    def target(self, robot: str, range_m: float, bearing_rad: float) -> tuple[float, float]:
        if self.spec.range_sigma_m > 0.0:
            range_m = max(
                range_m + self.stream(robot, "target_range").gauss(0.0, self.spec.range_sigma_m),
                0.0,
            )
        if self.spec.bearing_sigma_rad > 0.0:
            bearing_rad += self.stream(robot, "target_bearing").gauss(
                0.0, self.spec.bearing_sigma_rad
            )
        return range_m, wrap_angle(bearing_rad)
