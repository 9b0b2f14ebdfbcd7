"""Where each role is done from at the start, from the scenario's box and robots.

A role with an initial holder is done from that holder's start pose (in every shipped scenario
the pushers touch the box's rear edge and the watcher stands ahead). A role nobody holds at the
start gets the formation's station, in the box frame (x along its heading):

* pusher i of k: on the rear edge, x = -(depth/2 + robot radius), facing the box's heading,
  spread evenly from y = +3/8 width (i = 1, the left) to y = -3/8 width (i = k) — for the
  paper's 1.6 m box and k = 2 exactly the shipped pushers' ±0.6 m;
* the watcher: WATCHER_AHEAD_M beyond the box's front edge, facing the heading (the shipped
  watcher starts 1.5 m ahead of the centre of a 0.8 m deep box: 1.1 m beyond its front).

Later, a vacated role's station is its last holder's last pose (its renewals carry it): where
the role was being done, which is what the bidders' costs should measure.
"""

from __future__ import annotations

import math

from bus_schemas.messages import Pose2
from bus_schemas.roles import WATCHER_ROLE, pusher_role
from bus_schemas.scenario import AgentView, BoxSpec

WATCHER_AHEAD_M = 1.1
SPREAD_OF_WIDTH = 0.375  # the outer pushers' offset from the centre line, per box width


def formation_stations(box: BoxSpec, robot_radius_m: float, pushers: int) -> dict[str, Pose2]:
    """Every role's station at the start, for a team with ``pushers`` pushers."""
    offsets: dict[str, tuple[float, float]] = {
        WATCHER_ROLE: (box.depth_m / 2.0 + WATCHER_AHEAD_M, 0.0)
    }
    rear_x = -(box.depth_m / 2.0 + robot_radius_m)
    outer_y = SPREAD_OF_WIDTH * box.width_m
    for i in range(1, pushers + 1):
        offsets[pusher_role(i)] = (rear_x, outer_y - (i - 1) * 2.0 * outer_y / (pushers - 1))
    cos_t, sin_t = math.cos(box.theta_rad), math.sin(box.theta_rad)
    return {
        role: Pose2(
            x_m=box.x_m + cos_t * bx - sin_t * by,
            y_m=box.y_m + sin_t * bx + cos_t * by,
            theta_rad=box.theta_rad,
        )
        for role, (bx, by) in offsets.items()
    }


def start_stations(view: AgentView) -> dict[str, Pose2]:
    """Each role's station at the start: its initial holder's start pose, else the formation's."""
    stations = formation_stations(view.box, view.robot.radius_m, view.roles.pushers)
    for robot in view.team:
        if robot.role in stations:
            stations[robot.role] = Pose2(x_m=robot.x_m, y_m=robot.y_m, theta_rad=robot.theta_rad)
    return stations
