"""The perception's obstacle points go from the watcher's map to the pushers' strategy as they are.

One Point type from the wire to the strategy: the watcher publishes its map's own tuple, the
pusher hands the decoded tuple to the strategy, and the bytes on the wire are those recordings
made before the perception's points became a tuple (an array either way).
"""

from __future__ import annotations

import math

import msgspec

from agents import strategy as core
from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import PUSHER_LEFT, WATCHER, RunKeys
from bus_schemas.scenario import load_agent_view
from pushwatch.nodes.agent_shell import crew_of
from pushwatch.nodes.pusher import Pusher
from pushwatch.nodes.watcher import Watcher

# A perception as a recording made with ``obstacle_points: list[Point]`` holds it.
RECORDED = (
    b'{"header":{"sender":"watcher","seq":3,"tick":7,"stamp_ns":350000000},'
    b'"destination_valid":true,"destination":{"x_m":5.0,"y_m":15.0},'
    b'"destination_vx_mps":0.1,"destination_vy_mps":0.0,'
    b'"obstacle_points":[{"x_m":1.025,"y_m":-0.0},{"x_m":1.075,"y_m":0.025}],'
    b'"map_resolution_m":0.05}'
)
POINTS = (core.Point(x_m=1.025, y_m=-0.0), core.Point(x_m=1.075, y_m=0.025))


class Puts:
    def __init__(self) -> None:
        self.payloads: dict[str, bytes] = {}

    def put(self, key: str, payload: bytes) -> None:
        self.payloads[key] = payload


def signs(points: tuple[m.Point, ...]) -> list[float]:
    return [math.copysign(1.0, v) for p in points for v in (p.x_m, p.y_m)]


def test_a_recorded_perception_decodes_and_encodes_to_the_same_bytes() -> None:
    perception = codec.decode(m.Perception, RECORDED)
    assert perception.obstacle_points == POINTS and signs(perception.obstacle_points) == signs(
        POINTS
    )
    assert codec.encode(perception) == RECORDED


def test_the_watcher_publishes_its_maps_points_as_they_are() -> None:
    bus = Puts()
    keys = RunKeys("test")
    agent_view = load_agent_view("paper_static")
    watcher = Watcher(bus, keys, agent_view, crew_of(agent_view, WATCHER))  # type: ignore[arg-type]
    view = core.PerceptionView(core.Point(x_m=5.0, y_m=15.0), 0.1, 0.0, POINTS)
    watcher.publish_perception(7, 350_000_000, view)
    sent = codec.decode(m.Perception, bus.payloads[keys.perception])
    assert sent.obstacle_points == POINTS and signs(sent.obstacle_points) == signs(POINTS)
    assert sent.destination_valid and sent.destination == view.destination
    watcher.publish_perception(8, 400_000_000, core.PerceptionView(None, 0.0, 0.0, ()))
    unseen = codec.decode(m.Perception, bus.payloads[keys.perception])
    assert not unseen.destination_valid and unseen.obstacle_points == ()


def test_the_pusher_hands_the_decoded_points_to_the_strategy() -> None:
    agent_view = load_agent_view("paper_static")
    crew = crew_of(agent_view, PUSHER_LEFT)
    pusher = Pusher(Puts(), RunKeys("test"), agent_view, crew, "left")  # type: ignore[arg-type]
    perception = codec.decode(m.Perception, RECORDED)
    view = pusher._view(perception)
    assert view.obstacle_points is perception.obstacle_points  # no copy, no translation
    assert view.destination is perception.destination
    unseen = msgspec.structs.replace(perception, destination_valid=False)
    assert pusher._view(unseen).destination is None
