"""The simulated sensors' noise, and the ground truth's shape. Pure Python: no pymunk here.

The readings themselves are the contract's messages (bus_schemas.messages: RobotPose, LidarScan,
TargetSighting, BoxSensing): the world returns them as the simulator publishes them and the
strategy reads them, one type from sensor to decision. Angles are wrapped to [-π, π) so that
they stay bounded however many turns a robot makes.

Noise is Gaussian, with the scenario's standard deviations, drawn from random streams that the
World owns. Each (robot, sensor) pair has its own stream, seeded from the run's seed and the
pair's name, so whether and how often one sensor is read never shifts another's noise. With a
zero sigma a reading is exact and its stream is never drawn from.
"""

from __future__ import annotations

import random
from typing import NamedTuple

from bus_schemas.geometry import wrap_angle
from bus_schemas.messages import Pose2, RobotTruth
from bus_schemas.scenario import NoiseSpec


class Truth(NamedTuple):
    """The world as it is, exact. For the recorder and analysis only: no agent may read it."""

    tick: int
    sim_time_ns: int
    box: Pose2
    truck: Pose2
    robots: list[RobotTruth]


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

    def pose(self, robot: str, x_m: float, y_m: float, theta_rad: float) -> Pose2:
        sigma_m, sigma_rad = self.spec.pose_sigma_m, self.spec.pose_sigma_rad
        if sigma_m > 0.0:
            rng = self.stream(robot, "pose")
            x_m += rng.gauss(0.0, sigma_m)
            y_m += rng.gauss(0.0, sigma_m)
        if sigma_rad > 0.0:
            theta_rad += self.stream(robot, "pose_heading").gauss(0.0, sigma_rad)
        return Pose2(x_m=x_m, y_m=y_m, theta_rad=wrap_angle(theta_rad))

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
