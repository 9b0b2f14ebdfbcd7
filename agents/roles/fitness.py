"""A robot's cost for a role: how far it has to drive to the role's station and turn.

cost = distance + TURN_COST_M_PER_RAD × (the turn to face the station + the turn there to the
station's heading). A differential-drive robot turns on the spot at best, and near the box it
must not (agents/strategy: pivot turns lose the box), so a turn is priced as the path it costs:
0.3 m per radian makes a half turn (π) cost about one metre of driving, which is what turning
round on a common-centre arc of ~0.3 m radius beside the box takes. Lower is better; ties are
broken by the robot id (auction.py), never by float noise: every robot computes its own cost
once, and the announcer compares the numbers as they arrived.
"""

from __future__ import annotations

import math

from bus_schemas.geometry import wrap_angle
from bus_schemas.messages import Pose2

TURN_COST_M_PER_RAD = 0.3
# Closer than this the robot is at the station: only the heading at it counts.
AT_STATION_M = 1e-6


def cost(pose: Pose2, station: Pose2, turn_cost_m_per_rad: float = TURN_COST_M_PER_RAD) -> float:
    dx, dy = station.x_m - pose.x_m, station.y_m - pose.y_m
    distance = math.hypot(dx, dy)
    if distance < AT_STATION_M:
        turns = abs(wrap_angle(station.theta_rad - pose.theta_rad))
    else:
        bearing = math.atan2(dy, dx)
        turns = abs(wrap_angle(bearing - pose.theta_rad)) + abs(
            wrap_angle(station.theta_rad - bearing)
        )
    return distance + turn_cost_m_per_rad * turns
