"""A small team for the role tests: the paper's three robots and spares, all able to do both."""

from __future__ import annotations

from agents.roles.auction import RoleConfig
from agents.roles.network import Faults, LockstepNetwork
from bus_schemas.messages import Pose2
from bus_schemas.roles import team_roles

ROLES = team_roles(2)  # pusher_1, pusher_2, watcher
GRACE = 5


def pose(x_m: float, y_m: float, theta_rad: float = 0.0) -> Pose2:
    return Pose2(x_m=x_m, y_m=y_m, theta_rad=theta_rad)


POSES = {
    "watcher": pose(1.5, 0.0),
    "pusher_l": pose(-0.55, 0.6),
    "pusher_r": pose(-0.55, -0.6),
    "spare_1": pose(-2.0, 0.0),
    "spare_2": pose(-3.0, 2.0),
}
HOLDERS = {"watcher": "watcher", "pusher_1": "pusher_l", "pusher_2": "pusher_r"}
STATIONS = {role: POSES[robot] for role, robot in HOLDERS.items()}


def network(
    faults: Faults | None = None,
    robots: tuple[str, ...] = tuple(POSES),
    holders: dict[str, str] | None = None,
    reverse: bool = False,
) -> LockstepNetwork:
    holders = HOLDERS if holders is None else holders
    initial = {robot: role for role, robot in holders.items()}
    configs = {
        robot: RoleConfig(
            robot=robot,
            capabilities=frozenset({"watch", "push"}),
            roles=ROLES,
            grace_ticks=GRACE,
            initial_role=initial.get(robot),
        )
        for robot in robots
    }
    poses = {robot: POSES[robot] for robot in robots}
    faults = Faults() if faults is None else faults
    return LockstepNetwork(configs, STATIONS, holders, poses, faults, reverse_delivery=reverse)


def holders_at(net: LockstepNetwork, tick: int) -> dict[str, list[str]]:
    """role → the robots acting in it at ``tick``."""
    acting: dict[str, list[str]] = {role: [] for role in ROLES}
    for robot, role in net.history[tick].acting.items():
        if role is not None:
            acting[role].append(robot)
    return acting
