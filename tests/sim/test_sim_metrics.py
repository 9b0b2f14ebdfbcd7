"""Metrics, checked against numbers worked out by hand."""

from __future__ import annotations

import math

import pytest

from bus_schemas.geometry import box_corners
from sim.metrics import (
    ClearanceTracker,
    DeviationTracker,
    DriveWithoutBoxTracker,
    FormationMembers,
    convex_polygons_overlap,
    point_polygon_distance,
    polygon_distance,
)

UNIT_SQUARE = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]


def test_deviation_starts_at_zero_and_tracks_the_change_of_distance() -> None:
    tracker = DeviationTracker()
    assert tracker.initial_distance_m is None
    assert tracker.mean_m == 0.0
    # Paper start: pushers at (-0.55, ±0.6), box at the origin: d0 = 0.55.
    assert tracker.update((0.0, 0.0), (-0.55, 0.6), (-0.55, -0.6)) == 0.0
    assert tracker.initial_distance_m == pytest.approx(0.55)
    # Box 0.03 m further ahead: d = 0.58, deviation 0.03.
    assert tracker.update((1.03, 0.0), (0.45, 0.6), (0.45, -0.6)) == pytest.approx(0.03)
    # Box closer by 0.05 (a pusher ran into it): deviation 0.05, the sign does not matter.
    assert tracker.update((2.0, 0.0), (1.5, 0.5), (1.5, -0.5)) == pytest.approx(0.05)
    # Midpoint (3, 4) from the box at (0, 0): d = 5, deviation 4.45.
    assert tracker.update((0.0, 0.0), (3.0, 5.0), (3.0, 3.0)) == pytest.approx(4.45)
    assert tracker.current_m == pytest.approx(4.45)
    assert tracker.max_m == pytest.approx(4.45)
    assert tracker.samples == 4
    assert tracker.mean_m == pytest.approx((0.0 + 0.03 + 0.05 + 4.45) / 4)


def test_deviation_uses_the_midpoint_not_either_pusher() -> None:
    tracker = DeviationTracker()
    tracker.update((0.0, 0.0), (-1.0, 1.0), (-1.0, -1.0))  # d0 = 1
    # Pushers swing around but their midpoint stays 1 m behind: no deviation.
    assert tracker.update((0.0, 0.0), (-1.0, 3.0), (-1.0, -3.0)) == pytest.approx(0.0)
    assert tracker.update((0.0, 0.0), (-2.0, 0.0), (0.0, 0.0)) == pytest.approx(0.0)
    assert tracker.max_m == pytest.approx(0.0)


def test_box_corners_follow_the_heading() -> None:
    corners = box_corners(1.0, 2.0, math.pi / 2, width_m=1.6, depth_m=0.8)
    # Heading +y: depth (0.8) along y, width (1.6) along x.
    xs = sorted(round(x, 9) for x, _ in corners)
    ys = sorted(round(y, 9) for _, y in corners)
    assert xs == [0.2, 0.2, 1.8, 1.8]
    assert ys == [1.6, 1.6, 2.4, 2.4]


def test_point_to_polygon_distance() -> None:
    assert point_polygon_distance((0.5, 0.5), UNIT_SQUARE) == 0.0
    assert point_polygon_distance((2.0, 0.5), UNIT_SQUARE) == pytest.approx(1.0)
    # 3-4-5 triangle off the corner (1, 1).
    assert point_polygon_distance((4.0, 5.0), UNIT_SQUARE) == pytest.approx(5.0)
    assert point_polygon_distance((0.5, 0.5), list(reversed(UNIT_SQUARE))) == 0.0


def test_polygon_distance_and_overlap() -> None:
    right = [(x + 3.0, y) for x, y in UNIT_SQUARE]
    assert polygon_distance(UNIT_SQUARE, right) == pytest.approx(2.0)
    diamond = [(3.0, 0.5), (3.5, 0.0), (4.0, 0.5), (3.5, 1.0)]
    assert polygon_distance(UNIT_SQUARE, diamond) == pytest.approx(2.0)
    overlapping = [(x + 0.5, y + 0.5) for x, y in UNIT_SQUARE]
    assert convex_polygons_overlap(UNIT_SQUARE, overlapping)
    assert polygon_distance(UNIT_SQUARE, overlapping) == 0.0
    # Bounding boxes overlap, shapes do not: only the diamond's own edge normal (1, 1)
    # separates them. The gap is from the square's corner (1, 1) to the line x + y = 2.1.
    diamond_near_corner = [(0.6, 1.5), (1.5, 0.6), (2.4, 1.5), (1.5, 2.4)]
    assert not convex_polygons_overlap(UNIT_SQUARE, diamond_near_corner)
    assert polygon_distance(UNIT_SQUARE, diamond_near_corner) == pytest.approx(0.1 / math.sqrt(2))


def test_clearance_tracker_keeps_the_smallest_gaps() -> None:
    obstacle = [(3.0, -1.0), (4.0, -1.0), (4.0, 1.0), (3.0, 1.0)]
    tracker = ClearanceTracker([obstacle], box_width_m=1.6, box_depth_m=0.8, robot_radius_m=0.15)
    assert tracker.min_box_m == math.inf
    tracker.update(0.0, 0.0, 0.0, {"watcher": (1.5, 0.0)})
    assert tracker.min_box_m == pytest.approx(3.0 - 0.4)
    assert tracker.min_robot_m["watcher"] == pytest.approx(3.0 - 1.5 - 0.15)
    tracker.update(1.0, 0.0, 0.0, {"watcher": (0.0, 0.0)})  # box nearer, watcher farther
    assert tracker.min_box_m == pytest.approx(2.0 - 0.4)
    assert tracker.min_robot_m["watcher"] == pytest.approx(1.35)
    tracker.update(2.9, 0.0, 0.0, {"watcher": (2.9, 0.0)})  # both inside: clearance 0
    assert tracker.min_box_m == 0.0
    assert tracker.min_any_robot_m == 0.0


def test_clearance_without_obstacles_is_infinite() -> None:
    tracker = ClearanceTracker([], box_width_m=1.6, box_depth_m=0.8, robot_radius_m=0.15)
    tracker.update(0.0, 0.0, 0.0, {"watcher": (1.0, 1.0)})
    assert tracker.min_box_m == math.inf
    assert tracker.min_any_robot_m == math.inf


def test_driving_away_from_the_box_counts_the_longest_stretch_only() -> None:

    tracker = DriveWithoutBoxTracker(box_width_m=1.6, box_depth_m=0.8, robot_radius_m=0.15)
    box = (0.0, 0.0, 0.0)
    # Touching the rear edge (x = -0.4), then 3 m away from it (a step that leaves counts),
    # back on it, then 1.45 m away.
    path = [
        (-0.55, 0.6),
        (-1.55, 0.6),
        (-2.55, 0.6),
        (-3.55, 0.6),
        (-0.55, 0.6),
        (-1.5, 0.6),
        (-2.0, 0.6),
    ]
    for x, y in path:
        tracker.update(*box, {"pusher_l": (x, y), "pusher_r": (-0.55, -0.6)})
    assert tracker.max_by_robot_m == {"pusher_l": pytest.approx(3.0), "pusher_r": 0.0}
    assert tracker.max_m == pytest.approx(3.0)


def test_a_pusher_that_stays_on_the_box_never_drives_without_it() -> None:

    tracker = DriveWithoutBoxTracker(box_width_m=1.6, box_depth_m=0.8, robot_radius_m=0.15)
    for k in range(20):  # box and pusher move together along x
        tracker.update(0.1 * k, 0.0, 0.0, {"pusher_l": (0.1 * k - 0.55, 0.6)})
    assert tracker.max_m == 0.0


def test_the_formation_follows_a_new_holder_from_the_tick_it_touches_the_box() -> None:
    follow = FormationMembers(("pusher_1", "pusher_2", "pusher_3"))
    touching = {"pusher_1": True, "pusher_2": False, "pusher_3": True, "spare_1": False}
    assert follow.sampled(touching)
    follow.replaced("watcher", "spare_2")  # not a pusher: nothing changes
    assert follow.members == ("pusher_1", "pusher_2", "pusher_3") and follow.sampled(touching)
    follow.replaced("pusher_2", "spare_1")
    assert follow.members == ("pusher_1", "spare_1", "pusher_3")
    assert not follow.sampled(touching)  # not at the box yet: no formation to measure
    assert follow.sampled({**touching, "spare_1": True})
    assert follow.sampled({**touching, "spare_1": False})  # once joined, measured from then on
