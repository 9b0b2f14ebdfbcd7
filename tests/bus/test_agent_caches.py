"""The agent shells' per-message caches give exactly what converting every message would."""

from __future__ import annotations

import math
from typing import Any

import msgspec

from agents import strategy as core
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from bus_schemas.scenario import load_agent_view
from pushwatch.nodes.pusher import SharedPoints
from pushwatch.nodes.watcher import Watcher


def decoded(points: list[tuple[float, float]]) -> list[m.Point]:
    """The points as a pusher gets them: a new list of new structs in every message."""
    raw = msgspec.json.encode([m.Point(x_m=x, y_m=y) for x, y in points])
    return msgspec.json.decode(raw, type=list[m.Point])


def converted(source: list[m.Point]) -> tuple[core.Point, ...]:
    return tuple(core.Point(x_m=q.x_m, y_m=q.y_m) for q in source)


def signs(points: tuple[core.Point, ...]) -> list[float]:
    return [math.copysign(1.0, v) for p in points for v in (p.x_m, p.y_m)]


def test_shared_points_reuses_the_tuple_while_the_points_are_equal() -> None:
    cache = SharedPoints()
    first = cache.of(decoded([(1.0, 2.0), (3.5, -1.25)]))
    again = cache.of(decoded([(1.0, 2.0), (3.5, -1.25)]))
    assert again is first and first == converted(decoded([(1.0, 2.0), (3.5, -1.25)]))
    changed = cache.of(decoded([(1.0, 2.0), (3.5, -1.0)]))
    assert changed is not first and changed == (
        core.Point(x_m=1.0, y_m=2.0),
        core.Point(x_m=3.5, y_m=-1.0),
    )
    assert cache.of(decoded([])) == ()


def test_shared_points_never_reuses_across_signed_zeros() -> None:
    cache = SharedPoints()
    positive = cache.of(decoded([(0.0, 1.0)]))
    negative = cache.of(decoded([(-0.0, 1.0)]))  # == the previous list, but not the same bits
    assert signs(positive) == [1.0, 1.0] and signs(negative) == [-1.0, 1.0]


def test_shared_points_of_the_same_list_is_the_same_tuple() -> None:
    cache = SharedPoints()
    source = decoded([(0.0, -0.0)])
    assert cache.of(source) is cache.of(source)


class NoBus:
    def put(self, key: str, payload: bytes) -> None:
        pass


def test_watcher_shares_the_map_points_as_built_once_per_map() -> None:
    watcher = Watcher(NoBus(), RunKeys("test"), load_agent_view("paper_static"))  # type: ignore[arg-type]
    points = (core.Point(x_m=1.025, y_m=0.025), core.Point(x_m=1.075, y_m=-0.025))
    shared: Any = watcher._shared_points(points)
    assert shared == [m.Point(x_m=1.025, y_m=0.025), m.Point(x_m=1.075, y_m=-0.025)]
    assert watcher._shared_points(points) is shared  # the same map value: the same list
    other = (core.Point(x_m=1.025, y_m=0.025),)
    assert watcher._shared_points(other) == [m.Point(x_m=1.025, y_m=0.025)]
    assert watcher._shared_points(()) == []
