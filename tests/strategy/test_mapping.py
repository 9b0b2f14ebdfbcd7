"""The watcher's obstacle map, destination from sightings, velocity estimate, clustering."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.strategy.clusters import cluster_points
from agents.strategy.geometry import Point
from agents.strategy.mapping import (
    empty_map,
    map_points,
    predict_destination,
    scan_hits,
    sighting_to_world,
    update_destination,
    update_map,
)
from tests.strategy.readings import mk_pose, mk_scan, mk_sighting

RES = 0.05


def xy(p: Point) -> tuple[float, float]:
    return (p.x_m, p.y_m)


def test_scan_hits_in_world_frame() -> None:
    # Robot at (1, 2) heading +y; 4 rays from -π (behind) CCW by π/2: behind, right, ahead, left.
    pose = mk_pose(1.0, 2.0, math.pi / 2)
    scan = mk_scan(-math.pi, math.pi / 2, 5.0, (1.0, 5.0, 2.0, 7.0))
    hits = scan_hits(pose, scan)
    assert len(hits) == 2  # 5.0 = range_max and 7.0 > range_max: no return
    assert xy(hits[0]) == pytest.approx((1.0, 1.0))  # 1 m behind
    assert xy(hits[1]) == pytest.approx((1.0, 4.0))  # 2 m ahead


def test_map_snaps_to_cell_centres_and_is_immutable() -> None:
    pose = mk_pose(0.0, 0.0, 0.0)
    scan = mk_scan(0.0, math.pi / 2, 5.0, (1.01, 5.0, 5.0, 5.0))  # one hit at (1.01, 0)
    before = empty_map(RES)
    after = update_map(before, pose, scan)
    assert before.cells == frozenset()  # the old value is untouched
    assert after.cells == {(20, 0)}
    (only,) = map_points(after)
    assert xy(only) == pytest.approx((1.025, 0.025))
    assert update_map(after, pose, scan) is after  # nothing new: the same value


def test_map_points_sorted_and_independent_of_scan_order() -> None:
    scans = [
        (mk_pose(0.0, 0.0, 0.0), mk_scan(0.0, 0.5, 5.0, (1.0, 2.0, 3.0))),
        (mk_pose(2.0, 1.0, 1.0), mk_scan(-1.0, 0.3, 5.0, (0.5, 4.9, 1.7, 2.2))),
        (mk_pose(-1.0, 3.0, 2.5), mk_scan(0.2, 0.7, 5.0, (3.3, 0.2))),
    ]
    m1 = empty_map(RES)
    for pose, scan in scans:
        m1 = update_map(m1, pose, scan)
    m2 = empty_map(RES)
    for pose, scan in reversed(scans):
        m2 = update_map(m2, pose, scan)
    assert m1 == m2
    pts = map_points(m1)
    assert list(pts) == sorted(pts) and len(pts) == 9


def test_sighting_to_world() -> None:
    # Watcher at (0, 0) heading +y sees the truck 10 m away, 90° to its right: at (10, 0).
    p = sighting_to_world(mk_pose(0.0, 0.0, math.pi / 2), mk_sighting(True, 10.0, -math.pi / 2))
    assert xy(p) == pytest.approx((10.0, 0.0))


def test_destination_velocity_converges_to_a_moving_truck() -> None:
    dt = 0.05
    estimate = None
    for tick in range(2000):
        estimate = update_destination(
            estimate, Point(x_m=5.0 + 0.1 * tick * dt, y_m=15.0), tick, dt
        )
    assert estimate is not None
    assert estimate.vx_mps == pytest.approx(0.1, abs=1e-3)
    assert estimate.vy_mps == pytest.approx(0.0, abs=1e-6)
    assert estimate.position.x_m == pytest.approx(5.0 + 0.1 * 1999 * dt, abs=1e-3)
    # Unseen for 20 ticks (1 s): carried forward at its velocity.
    ahead = predict_destination(estimate, 2019, dt)
    assert ahead.x_m - estimate.position.x_m == pytest.approx(0.1, abs=1e-3)


def test_destination_velocity_of_a_static_truck_stays_small_under_noise() -> None:
    rng = random.Random(1)
    estimate = None
    for tick in range(1000):
        measured = Point(x_m=5.0 + rng.gauss(0.0, 0.13), y_m=15.0 + rng.gauss(0.0, 0.13))
        estimate = update_destination(estimate, measured, tick, 0.05)
    assert estimate is not None
    assert math.hypot(estimate.vx_mps, estimate.vy_mps) < 0.02
    assert math.hypot(estimate.position.x_m - 5.0, estimate.position.y_m - 15.0) < 0.15


def test_first_sighting_starts_at_rest() -> None:
    e = update_destination(None, Point(x_m=1.0, y_m=2.0), 7, 0.05)
    assert (e.position, e.vx_mps, e.vy_mps, e.tick) == (Point(x_m=1.0, y_m=2.0), 0.0, 0.0, 7)


# ---------------------------------------------------------------------- clusters


def test_clusters_split_far_and_join_near_obstacles() -> None:
    square_a = tuple(Point(x_m=5.0 + 0.05 * i, y_m=0.5) for i in range(16))
    square_b = tuple(Point(x_m=13.0 + 0.05 * i, y_m=-0.5) for i in range(16))  # 8 m on
    near = (Point(x_m=6.5, y_m=0.5),)  # 0.75 m from square_a's end: the box cannot pass between
    clusters = cluster_points(square_a + square_b + near, link_m=2.0)
    assert len(clusters) == 2
    assert set(clusters[0]) == set(square_a + near) and set(clusters[1]) == set(square_b)


def test_a_wall_seen_as_sparse_hits_is_one_cluster() -> None:
    wall = tuple(
        Point(x_m=7.0, y_m=0.45 + 0.4 * k) for k in range(11)
    )  # hits 0.4 m apart, 4 m long
    assert len(cluster_points(wall, link_m=2.0)) == 1


@given(st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), max_size=40), st.randoms())
def test_clusters_are_deterministic_and_order_free(
    raw: list[tuple[float, float]], rnd: random.Random
) -> None:
    pts = [Point(x_m=x, y_m=y) for x, y in raw]
    shuffled = pts[:]
    rnd.shuffle(shuffled)
    a = cluster_points(tuple(pts), 2.0)
    b = cluster_points(tuple(shuffled), 2.0)
    assert a == b
    # Points within the link distance are always together; the coarse grid only ever merges
    # points up to link + 2·√2·cell apart.
    where = {p: i for i, c in enumerate(a) for p in c}
    for p in pts:
        for q in pts:
            gap = math.hypot(p.x_m - q.x_m, p.y_m - q.y_m)
            if gap <= 2.0:
                assert where[p] == where[q]
    for i, c in enumerate(a):
        for j, d in enumerate(a):
            if i < j:
                assert min(math.dist((p.x_m, p.y_m), (q.x_m, q.y_m)) for p in c for q in d) > 2.0
