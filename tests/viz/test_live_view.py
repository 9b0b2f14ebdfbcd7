"""LiveView, the pure core of the live view: channels, schemas, latching, the scene's pace."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import jsonschema

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys, topic_of
from pushwatch.viz.live_view import LiveView
from pushwatch.viz.scene import scene_topic
from pushwatch.viz.scene_schema import SCENE_SCHEMA_NAME, scene_schema
from tests.analysis import synthetic as syn

KEYS = RunKeys("live")
MS = 1_000_000


@dataclass
class FakeSink:
    channels: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    logged: list[tuple[int, bytes, int]] = field(default_factory=list)

    def add_channel(
        self, topic: str, *, schema_name: str, schema: bytes, schema_encoding: str = "jsonschema"
    ) -> int:
        self.channels[len(self.channels) + 1] = (topic, schema_name, schema)
        return len(self.channels)

    def log(self, channel_id: int, payload: bytes, log_time_ns: int) -> None:
        self.logged.append((channel_id, payload, log_time_ns))

    def id_of(self, key: str) -> int:
        """The channel of a bus key (advertised under its topic) or of a derived topic."""
        topic = topic_of(key)
        return next(i for i, (t, _, _) in self.channels.items() if t == topic)

    def on(self, topic: str) -> list[bytes]:
        channel = self.id_of(topic)
        return [p for c, p, _ in self.logged if c == channel]


def world() -> bytes:
    return codec.encode(syn.world_description(m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)))


def truth(tick: int) -> bytes:
    header = m.Header(sender="sim", seq=tick, tick=tick, stamp_ns=tick * syn.PERIOD_NS)
    return codec.encode(syn.truth_at(header, tick, 5.75))


def test_each_key_is_a_channel_with_its_schema_and_bytes_as_they_came() -> None:
    sink = FakeSink()
    view = LiveView(KEYS, sink)
    assert sink.channels[view.scene_channel][:2] == (scene_topic, SCENE_SCHEMA_NAME)
    assert json.loads(sink.channels[view.scene_channel][2]) == scene_schema()
    view.on_batch([(KEYS.world, world()), (KEYS.truth, truth(0)), (KEYS.truth, truth(1))], 5)
    view.on_batch([(f"{KEYS.prefix}/something/else", b'{"a":1}')], 6)
    _, name, schema = sink.channels[sink.id_of(KEYS.truth)]
    assert name == "pushwatch.GroundTruth" and schema == codec.json_schema_bytes(m.GroundTruth)
    assert sink.channels[sink.id_of(f"{KEYS.prefix}/something/else")][1:] == ("", b"")
    assert sink.on(KEYS.truth) == [truth(0), truth(1)]
    # Topics as in a recording, so one layout fits both: the key under the run's prefix.
    assert [t for t, _, _ in sink.channels.values()] == view.topics == [
        scene_topic, "/truth/world", "/truth/state", "/something/else"
    ]  # fmt: skip
    assert [t for _, _, t in sink.logged] == [5, 5, 5, 6]
    assert sink.on(scene_topic) == []  # nobody watches the scene: none is built
    assert view.messages == 4


def test_a_new_subscriber_gets_the_latest_message_and_the_scene_of_the_latest_truth() -> None:
    sink = FakeSink()
    view = LiveView(KEYS, sink)
    view.on_batch([(KEYS.world, world()), (KEYS.truth, truth(0)), (KEYS.truth, truth(3))], 0)
    view.on_subscription(7, sink.id_of(KEYS.world), True, 10)
    assert sink.on(KEYS.world) == [world(), world()]
    view.on_subscription(7, view.scene_channel, True, 10)
    (scene,) = sink.on(scene_topic)
    update = json.loads(scene)
    jsonschema.Draft202012Validator(scene_schema()).validate(update)
    box = next(e for e in update["entities"] if e["id"] == "box")
    assert box["timestamp"] == {"sec": 0, "nsec": 3 * syn.PERIOD_NS}


def test_the_scene_is_paced_by_the_wall_clock_and_the_last_truth_is_shown_at_the_end() -> None:
    sink = FakeSink()
    view = LiveView(KEYS, sink, scene_max_hz=10)  # at most one scene per 100 ms of wall time
    view.on_batch([(KEYS.world, world())], 0)
    view.on_subscription(1, view.scene_channel, True, 0)
    for tick in range(10):  # ten ticks within 45 ms of wall time: one scene
        view.on_batch([(KEYS.truth, truth(tick))], tick * 5 * MS)
    assert view.scenes == 1
    view.on_batch([(KEYS.truth, truth(10))], 200 * MS)  # 100 ms later: the next one
    view.on_batch([(KEYS.truth, truth(11))], 201 * MS)
    assert view.scenes == 2
    view.on_batch([(KEYS.summary, b"{}")], 202 * MS)
    assert view.summary_seen and view.scenes == 3
    last = json.loads(sink.on(scene_topic)[-1])
    box = next(e for e in last["entities"] if e["id"] == "box")
    assert box["timestamp"]["nsec"] == 11 * syn.PERIOD_NS % 1_000_000_000


def test_caught_up_once_every_client_holds_every_channel() -> None:
    sink = FakeSink()
    view = LiveView(KEYS, sink)
    assert view.caught_up()  # no client
    view.on_batch([(KEYS.world, world())], 0)
    view.on_subscription(1, view.scene_channel, True, 0)
    assert not view.caught_up()
    view.on_subscription(1, sink.id_of(KEYS.world), True, 0)
    assert view.caught_up()
    view.on_batch([(KEYS.summary, b"{}")], 0)  # a channel opens: not yet held
    assert not view.caught_up()
    for channel in (view.scene_channel, sink.id_of(KEYS.world)):
        view.on_subscription(1, channel, False, 0)  # the client leaves
    assert view.caught_up()
