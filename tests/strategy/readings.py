"""The contract's readings, made short for strategy tests (the strategy reads them as they
arrive from the bus; the header is the simulator's business and means nothing here)."""

from __future__ import annotations

from collections.abc import Sequence

from bus_schemas import messages as m

HEADER = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)


def mk_pose(x_m: float, y_m: float, theta_rad: float) -> m.Pose2:
    return m.Pose2(x_m=x_m, y_m=y_m, theta_rad=theta_rad)


def mk_scan(
    angle_min_rad: float, angle_increment_rad: float, range_max_m: float, ranges_m: Sequence[float]
) -> m.LidarScan:
    return m.LidarScan(
        header=HEADER, robot="watcher", angle_min_rad=angle_min_rad,
        angle_increment_rad=angle_increment_rad, range_max_m=range_max_m, ranges_m=list(ranges_m),
    )  # fmt: skip


def mk_sighting(visible: bool, range_m: float, bearing_rad: float) -> m.TargetSighting:
    return m.TargetSighting(
        header=HEADER, robot="watcher", visible=visible, range_m=range_m, bearing_rad=bearing_rad
    )


def mk_box(
    angle_min_rad: float,
    angle_increment_rad: float,
    range_max_m: float,
    ranges_m: Sequence[float],
    in_contact: bool,
) -> m.BoxSensing:
    return m.BoxSensing(
        header=HEADER, robot="pusher_l", angle_min_rad=angle_min_rad,
        angle_increment_rad=angle_increment_rad, range_max_m=range_max_m, ranges_m=list(ranges_m),
        in_contact=in_contact,
    )  # fmt: skip
