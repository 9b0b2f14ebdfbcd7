"""A pusher's own pose on a tick whose pose measurement a fault withheld.

The pusher knows the pose it acted on at the previous tick and the wheel speeds it commanded
then, and the control period is fixed: the unicycle model (Eq. (1)) carries that pose one tick
on. The estimate ignores what the drivers did with the command (a lost command stops the
robot, wheels slip), so it is trusted for ``dead_reckoning_ticks`` ticks in a row only; beyond
that the pusher stops, as it did on every blind tick before.
"""

from __future__ import annotations

import math

from agents.strategy.geometry import Pose
from agents.strategy.wheels import WheelSpeeds, body_velocity
from bus_schemas.geometry import wrap_angle
from bus_schemas.scenario import RobotParams

# Below this turn rate the arc is a straight line (avoids dividing by ~0).
_STRAIGHT_RADPS = 1e-9


def dead_reckoned(pose: Pose, wheels: WheelSpeeds, robot: RobotParams, dt_s: float) -> Pose:
    """``pose`` carried ``dt_s`` on at constant ``wheels``: the exact arc of Eq. (1)."""
    v, omega = body_velocity(wheels, robot)
    theta = pose.theta_rad
    if abs(omega) < _STRAIGHT_RADPS:
        dx, dy = v * dt_s * math.cos(theta), v * dt_s * math.sin(theta)
    else:
        turned = theta + omega * dt_s
        radius = v / omega
        dx = radius * (math.sin(turned) - math.sin(theta))
        dy = -radius * (math.cos(turned) - math.cos(theta))
    return Pose(x_m=pose.x_m + dx, y_m=pose.y_m + dy, theta_rad=wrap_angle(theta + omega * dt_s))


__all__ = ["dead_reckoned"]
