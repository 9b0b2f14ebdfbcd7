"""The strategy's caches and pre-filters change no result: each against what it stands in for.

Every derived value kept in a state (the map's sorted points, the formation's PointIndex) must
equal the value recomputed from scratch, and every pre-filter must keep every point its exact
test could accept. Floats are compared exactly (==, plus the sign of zero where it could matter).
"""

from __future__ import annotations

import math
import random
from dataclasses import replace
from functools import lru_cache
from itertools import pairwise

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.strategy.clusters import Cluster, cluster_points
from agents.strategy.formation import (
    FormationState,
    _may_fire,
    _Scene,
    _scene,
    _sweep_points,
    formation_footprint,
    formation_step,
    initial_formation_state,
    turn_clear_angle,
)
from agents.strategy.geometry import Frame, Point, Pose, distance, to_local
from agents.strategy.mapping import (
    ObstacleMap,
    PerceptionView,
    cell_centre,
    empty_map,
    map_points,
    update_map,
)
from agents.strategy.point_index import PointIndex, index_points, near
from agents.strategy.watcher import _near_points
from agents.strategy.wheels import Turn
from tests.strategy.conftest import BOX, PARAMS, ROBOT, SPACING, pushers_at, view
from tests.strategy.readings import mk_pose, mk_scan

RES = 0.05
coord = st.floats(min_value=-60.0, max_value=60.0, allow_nan=False)
angle = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)
cells = st.frozensets(st.tuples(st.integers(-200, 200), st.integers(-200, 200)), max_size=80)


def same_bits(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return a == b and all(
        math.copysign(1.0, x) == math.copysign(1.0, y) for x, y in zip(a, b, strict=True)
    )


# ---------------------------------------------------------------------- geometry


@given(coord, coord, angle, coord, coord)
def test_frame_local_is_to_local_bit_for_bit(
    x: float, y: float, theta: float, px: float, py: float
) -> None:
    pose, p = mk_pose(x, y, theta), Point(x_m=px, y_m=py)
    a, b = Frame.of(pose).local(p), to_local(pose, p)
    assert same_bits((a.x_m, a.y_m), (b.x_m, b.y_m))


# ---------------------------------------------------------------------- the map


def recomputed_points(m: ObstacleMap) -> tuple[Point, ...]:
    """map_points as it was computed before the cache: sorted cells' centres."""
    return tuple(cell_centre(c, m.resolution_m) for c in sorted(m.cells))


@given(st.lists(cells, min_size=1, max_size=6))
def test_a_grown_map_has_the_points_of_a_fresh_one(
    additions: list[frozenset[tuple[int, int]]],
) -> None:
    grown = empty_map(RES)
    for new in additions:
        grown = ObstacleMap(RES, grown.cells | new, grown)
        fresh = ObstacleMap(RES, grown.cells)
        assert grown == fresh
        assert grown.points == fresh.points == recomputed_points(fresh)
        assert grown.sorted_cells == tuple(sorted(fresh.cells))


@given(cells, cells)
def test_growing_from_a_map_that_is_not_a_subset_derives_afresh(
    a: frozenset[tuple[int, int]], b: frozenset[tuple[int, int]]
) -> None:
    m = ObstacleMap(RES, b, ObstacleMap(RES, a))
    assert m.points == recomputed_points(m)


def test_map_points_is_the_maps_own_tuple_and_survives_replace() -> None:
    m = ObstacleMap(RES, frozenset({(3, 1), (1, 2), (1, -4)}))
    assert map_points(m) is m.points
    assert map_points(m) == recomputed_points(m)
    assert replace(m).points == m.points


def test_update_map_keeps_the_points_of_a_fresh_map() -> None:
    rng = random.Random(5)
    m = empty_map(RES)
    for _ in range(60):
        pose = mk_pose(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3))
        ranges = tuple(rng.choice([9.0, rng.uniform(0.1, 8.0)]) for _ in range(36))
        m = update_map(m, pose, mk_scan(-math.pi, 2 * math.pi / 36, 8.0, ranges))
        assert m.points == recomputed_points(ObstacleMap(RES, m.cells))


@given(cells)
def test_map_points_are_sorted_by_x_as_near_needs(c: frozenset[tuple[int, int]]) -> None:
    points = ObstacleMap(RES, c).points
    assert list(points) == sorted(points)


@given(cells, coord, coord, angle, st.floats(0.1, 4.0))
def test_watcher_near_points_are_those_of_transforming_every_point(
    c: frozenset[tuple[int, int]], x: float, y: float, theta: float, reach: float
) -> None:
    m = ObstacleMap(RES, frozenset((i + round(x / RES), j + round(y / RES)) for i, j in c))
    pose = mk_pose(x, y, theta)
    everything = tuple(
        q
        for q in (to_local(pose, p) for p in map_points(m))
        if abs(q.x_m) <= reach and abs(q.y_m) <= reach
    )
    assert _near_points(m, pose, reach) == everything


# ---------------------------------------------------------------------- clustering


@lru_cache(maxsize=4)
def reference_clusters(
    points: tuple[Point, ...], link_m: float, coarse_m: float
) -> tuple[Cluster, ...]:
    """cluster_points as first written: union-find over coarse cells, hypot per pair."""
    pts = tuple(sorted(set(points)))
    if not pts:
        return ()
    buckets: dict[tuple[int, int], list[Point]] = {}
    for p in pts:
        buckets.setdefault((math.floor(p.x_m / coarse_m), math.floor(p.y_m / coarse_m)), []).append(
            p
        )
    keys = sorted(buckets)
    parent = list(range(len(keys)))

    def find(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for n in range(len(keys)):
        for m in range(n + 1, len(keys)):
            di, dj = keys[m][0] - keys[n][0], keys[m][1] - keys[n][1]
            if coarse_m * math.hypot(max(abs(di) - 1, 0), max(abs(dj) - 1, 0)) <= link_m:
                a, b = find(n), find(m)
                parent[max(a, b)] = min(a, b)
    groups: dict[int, list[Point]] = {}
    for n, k in enumerate(keys):
        groups.setdefault(find(n), []).extend(buckets[k])
    return tuple(sorted((tuple(sorted(g)) for g in groups.values()), key=lambda g: g[0]))


def test_clusters_equal_the_reference_on_random_point_sets() -> None:
    rng = random.Random(11)
    for trial in range(300):
        n = rng.choice([0, 1, 7, 40, 200, 900])
        spread = rng.choice([1.0, 5.0, 30.0])
        points = tuple(
            Point(
                x_m=round(rng.uniform(-spread, spread), 2),
                y_m=round(rng.uniform(-spread, spread), 2),
            )
            for _ in range(n)
        )
        link = rng.choice([0.0, 0.3, 1.0, 2.0, 2.6])
        coarse = rng.choice([0.1, 0.25, 0.5])  # 0.1 with 900 points: the many-cells branch
        assert cluster_points(points, link, coarse) == reference_clusters(points, link, coarse), (
            trial
        )


# ---------------------------------------------------------------------- the formation's index


def random_points(rng: random.Random, n: int, spread: float) -> tuple[Point, ...]:
    return tuple(
        Point(
            x_m=round(rng.uniform(-spread, spread), 3), y_m=round(rng.uniform(-spread, spread), 3)
        )
        for _ in range(n)
    )


def test_near_keeps_every_point_of_the_annulus_in_order() -> None:
    rng = random.Random(2)
    for _ in range(400):
        points = tuple(sorted(random_points(rng, rng.choice([0, 5, 60]), 6.0)))
        centre = Point(x_m=rng.uniform(-6, 6), y_m=rng.uniform(-6, 6))
        outer, inner = rng.uniform(0.0, 5.0), rng.choice([0.0, rng.uniform(0.0, 3.0)])
        found = near(points, centre, outer, inner)
        exact = [p for p in points if inner <= distance(p, centre) <= outer]
        assert set(exact) <= set(found)
        assert found == [p for p in points if p in set(found)]
        # ... and (the margin is tiny) nothing clearly outside.
        assert all(inner - 1e-6 <= distance(p, centre) <= outer + 1e-6 for p in found)


def test_index_unhandled_and_clusters_are_those_of_the_original_filter() -> None:
    rng = random.Random(3)
    for _ in range(100):
        points = random_points(rng, 80, 8.0)
        handled = frozenset(p for p in points if rng.random() < 0.3)
        index = index_points(points, handled, 2.0)
        unhandled = tuple(p for p in points if p not in handled)
        assert index.by_x == tuple(sorted(points))
        assert index.clusters() == cluster_points(unhandled, 2.0)
        assert index.serves(points, handled, 2.0)
        assert not index.serves(tuple(points), frozenset(handled), 2.5)


def test_sweep_points_give_the_clear_angle_of_all_points() -> None:
    rng = random.Random(4)
    fp = formation_footprint(ROBOT, BOX, SPACING)
    for trial in range(300):
        x, y, theta = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi)
        left, right = pushers_at(x, y, theta)
        points = random_points(rng, 60, 8.0)
        state = initial_formation_state(left, right)
        scene = _scene_of(state, left, right, points)
        for turn in (Turn.LEFT, Turn.RIGHT):
            for margin in (0.0, PARAMS.sweep_margin_m):
                everything = tuple(to_local(scene.vir, p) for p in points)
                full = turn_clear_angle(everything, turn, scene.radius_m, fp, margin)
                some = turn_clear_angle(
                    _sweep_points(scene, turn, margin), turn, scene.radius_m, fp, margin
                )
                assert full == some, (trial, turn, margin)


def test_every_point_that_fires_is_a_may_fire_candidate() -> None:
    rng = random.Random(6)
    fired = 0
    for _ in range(400):
        left, right = pushers_at(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-4, 4))
        points = random_points(rng, 120, 7.0)
        scene = _scene_of(initial_formation_state(left, right), left, right, points)
        firing = {p for p in scene.index.unhandled if scene.fires(p)}
        assert firing <= set(_may_fire(scene))
        fired += len(firing)
    assert fired > 100  # the test saw many points in the way


def _scene_of(state: FormationState, left: Pose, right: Pose, points: tuple[Point, ...]) -> _Scene:
    perception = view(Point(x_m=30.0, y_m=0.0), *points)
    assert perception.destination is not None
    return _scene(state, left, right, perception, perception.destination, PARAMS, ROBOT, BOX, 0.1)


def _drive(keep_index: bool, points_by_tick: list[tuple[Point, ...]]) -> list[FormationState]:
    """A formation driving +x past obstacles; keep_index False drops the cache every step."""
    left, right = pushers_at(0.0, 0.0)
    state = initial_formation_state(left, right)
    states = []
    for k, points in enumerate(points_by_tick):
        left, right = pushers_at(0.05 * k, 0.002 * k, 0.001 * k)
        state = formation_step(
            state, left, right, view(Point(x_m=25.0, y_m=0.5), *points), PARAMS, ROBOT, BOX
        )
        states.append(state)
        if not keep_index:
            state = replace(state, index=None)
    return states


@pytest.mark.parametrize("y0", [-1.0, -1.01])  # the wall has points with y = 0.0, or none
def test_formation_steps_are_the_same_with_and_without_the_index(y0: float) -> None:
    rng = random.Random(8)
    wall = [Point(x_m=6.0 + 0.05 * i, y_m=y0 + 0.05 * j) for i in range(4) for j in range(40)]
    seen: tuple[Point, ...] = ()
    points_by_tick = []
    for _ in range(240):
        if rng.random() < 0.3:  # the map grows on some ticks, as the watcher's does
            seen = tuple(sorted(set(seen) | set(rng.sample(wall, 12))))
        points_by_tick.append(seen)
    with_index, without = _drive(True, points_by_tick), _drive(False, points_by_tick)
    # As over the bus: every tick's points are new objects (view() sorts them into a new tuple).
    decoded = _drive(True, [copies(points) for points in points_by_tick])
    assert with_index == without == decoded
    assert [s.shape for s in with_index] == [s.shape for s in without]
    assert len({s.mode for s in with_index}) > 2  # it did avoid something
    reused = sum(a.index is b.index for a, b in pairwise(decoded))
    if y0 == -1.01:  # no zero: equal points are reused, and most ticks keep their index
        assert reused > 100


def copies(points: tuple[Point, ...]) -> tuple[Point, ...]:
    """Equal points in new objects, as every perception decoded from the bus brings them."""
    return tuple(Point(x_m=p.x_m, y_m=p.y_m) for p in points)


def stepped(state: FormationState, points: tuple[Point, ...]) -> FormationState:
    left, right = pushers_at(0.0, 0.0)
    perception = PerceptionView(Point(x_m=20.0, y_m=0.0), 0.0, 0.0, points)
    return formation_step(state, left, right, perception, PARAMS, ROBOT, BOX)


def test_the_index_is_reused_while_the_points_are_equal() -> None:
    points = (Point(x_m=5.0, y_m=0.1), Point(x_m=5.0, y_m=0.2))
    state = stepped(initial_formation_state(*pushers_at(0.0, 0.0)), points)  # STOP -> resume
    state = stepped(state, points)
    first = state.index
    assert isinstance(first, PointIndex)
    assert stepped(state, points).index is first  # the same tuple
    state = stepped(state, copies(points))
    assert state.index is first  # an equal tuple, decoded anew: the same index
    moved = (Point(x_m=5.0, y_m=0.1), Point(x_m=5.0, y_m=0.25))
    state = stepped(state, moved)
    assert state.index is not first and state.index is not None
    assert state.index.points is moved and state.index.by_x == moved


def test_the_index_is_never_reused_across_signed_zeros() -> None:
    positive = (Point(x_m=5.0, y_m=0.0), Point(x_m=5.0, y_m=0.2))
    negative = (Point(x_m=5.0, y_m=-0.0), Point(x_m=5.0, y_m=0.2))  # == positive, other bits
    state = stepped(initial_formation_state(*pushers_at(0.0, 0.0)), positive)
    state = stepped(state, positive)
    first = state.index
    assert first is not None and positive == negative
    state = stepped(state, negative)
    assert state.index is not first and state.index is not None
    assert [math.copysign(1.0, p.y_m) for p in state.index.by_x] == [-1.0, 1.0]
    assert stepped(state, copies(negative)).index is not state.index  # a zero: by identity only
    nothing: frozenset[Point] = frozenset()
    index = index_points(negative, nothing, 2.0)
    assert index.serves(negative, nothing, 2.0) and not index.serves(positive, nothing, 2.0)


def test_the_index_is_rebuilt_when_the_handled_set_or_the_link_changes() -> None:
    points = (Point(x_m=5.0, y_m=0.1), Point(x_m=6.0, y_m=0.2))
    handled = frozenset(points[:1])
    index = index_points(points, handled, 2.0)
    assert index.serves(copies(points), handled, 2.0)
    assert not index.serves(copies(points), frozenset(copies(points[:1])), 2.0)  # by identity
    assert not index.serves(copies(points), handled, 2.5)


@settings(max_examples=50)
@given(st.integers(0, 10_000))
def test_the_index_is_not_part_of_the_state_value(seed: int) -> None:
    rng = random.Random(seed)
    left, right = pushers_at(0.0, 0.0)
    state = initial_formation_state(left, right)
    points = random_points(rng, 10, 5.0)
    indexed = replace(state, index=index_points(points, frozenset(), 2.0))
    assert indexed == state and repr(indexed) == repr(state)
