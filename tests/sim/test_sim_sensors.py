"""The noise model and angle wrapping, without a world."""

from __future__ import annotations

import math
import random

import pytest

from bus_schemas.geometry import wrap_angle
from bus_schemas.messages import Pose2
from bus_schemas.scenario import NoiseSpec
from sim.sensors import SensorNoise


class NoDrawsAllowed(SensorNoise):
    def stream(self, robot: str, sensor: str) -> random.Random:
        raise AssertionError(f"drew noise for {robot}/{sensor} with a zero sigma")


def test_zero_sigmas_give_exact_readings_and_never_touch_a_stream() -> None:
    noise = NoDrawsAllowed(NoiseSpec(), seed=1)
    assert noise.pose("watcher", 1.0, 2.0, 0.5) == Pose2(x_m=1.0, y_m=2.0, theta_rad=0.5)
    ranges = [1.0, 5.0, 2.5]
    noise.ranges("watcher", "lidar", ranges, 5.0)
    assert ranges == [1.0, 5.0, 2.5]
    assert noise.target("watcher", 3.0, 0.25) == (3.0, 0.25)


def test_only_rays_with_a_return_get_range_noise() -> None:
    noise = SensorNoise(NoiseSpec(range_sigma_m=0.05), seed=1)
    ranges = [1.0, 5.0, 2.5, 5.0]
    noise.ranges("watcher", "lidar", ranges, 5.0)
    assert ranges[1] == ranges[3] == 5.0
    assert ranges[0] != 1.0 and ranges[2] != 2.5
    assert all(0.0 <= r <= 5.0 for r in ranges)


def test_streams_are_independent_per_robot_and_sensor() -> None:
    noise = SensorNoise(NoiseSpec(pose_sigma_m=0.1), seed=1)
    draws = {
        (robot, sensor): noise.stream(robot, sensor).random()
        for robot in ("watcher", "pusher_l")
        for sensor in ("pose", "lidar")
    }
    assert len(set(draws.values())) == 4
    again = SensorNoise(NoiseSpec(pose_sigma_m=0.1), seed=1)
    assert again.stream("pusher_l", "lidar").random() == draws[("pusher_l", "lidar")]


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [(0.0, 0.0), (math.pi, -math.pi), (-math.pi, -math.pi), (3 * math.pi / 2, -math.pi / 2)],
)
def test_wrap_angle_lands_in_minus_pi_to_pi(angle: float, wrapped: float) -> None:
    assert wrap_angle(angle) == pytest.approx(wrapped)
    assert wrap_angle(angle + 20 * math.pi) == pytest.approx(wrapped, abs=1e-9)
