"""No spare left (issue 14): the pushers go on with the last map only while the corridor ahead
is clear and was within the lost watcher's last view, else stop and say why."""

from __future__ import annotations

from agents.strategy.degraded import (
    DegradedVerdict,
    degraded_stall,
    degraded_verdict,
    stopping_distance_m,
)
from agents.strategy.geometry import Point, Pose
from agents.strategy.pusher_tick import STALLED_EVENT
from tests.strategy.conftest import BOX, PARAMS, ROBOT, SENSORS, pushers_at, view
from tests.strategy.readings import mk_pose

LEFT, RIGHT = pushers_at(0.0, 0.0)  # heading +x: the box's front edge at x = 0.95
DEST = Point(x_m=10.0, y_m=0.0)
NEAR_WATCHER = mk_pose(2.0, 0.0, 0.0)


def _verdict(
    *points: Point, watcher: Pose | None = NEAR_WATCHER, dest: Point | None = DEST
) -> DegradedVerdict:
    return degraded_verdict(
        view(dest, *points), LEFT, RIGHT, watcher, SENSORS.lidar_range_m, BOX, ROBOT, PARAMS, 10
    )


def test_the_stopping_distance_is_two_ticks_at_top_speed() -> None:
    assert abs(stopping_distance_m(ROBOT, 10) - 0.08) < 1e-12


def test_a_clear_mapped_corridor_lets_the_pushers_go_on() -> None:
    verdict = _verdict(Point(x_m=1.5, y_m=2.0))  # beside the corridor: not in the way
    assert verdict.go and degraded_stall(verdict) is None


def test_a_mapped_point_in_the_corridor_stops_them_and_says_why() -> None:
    verdict = _verdict(Point(x_m=1.3, y_m=0.5))
    assert not verdict.go and "mapped obstacle" in verdict.reason
    event = degraded_stall(verdict)
    assert event is not None and event.kind == STALLED_EVENT


def test_beyond_the_watchers_last_view_they_stop() -> None:
    verdict = _verdict(watcher=mk_pose(-6.0, 0.0, 0.0))
    assert not verdict.go and "not mapped" in verdict.reason


def test_without_a_destination_or_a_last_watcher_pose_they_stop() -> None:
    assert not _verdict(dest=None).go
    assert not _verdict(watcher=None).go
