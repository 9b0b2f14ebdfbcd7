"""A run's bus, live, as Foxglove channels: what the view node shows. Pure (no I/O, no clock).

:class:`LiveView` gets every message of the run (``on_batch``, with the wall time it arrived)
and logs it unchanged to a :class:`Sink` (the Foxglove WebSocket server of
:mod:`pushwatch.viz.foxglove_ws`, or a test's), on one channel per key, advertised when its
first message comes under the topic a recording gives that key (``/sim/clock``, the key
relative to the run's prefix: :func:`bus_schemas.keys.topic_of`, so one layout fits live runs
and recordings of any run) with the JSON Schema of its type (the same name and bytes a
recording's channel carries: :func:`bus_schemas.codec.key_schema`). ``/foxglove/scene`` is
advertised from the start, with Foxglove's SceneUpdate schema, and built from the bus as the
recorder builds it (:class:`~pushwatch.viz.scene.SceneStream`, of the team the run's world
description names: spares and k pushers labelled by role as in the recording) — but only
while a client is subscribed to it, and at most :data:`SCENE_MAX_HZ` times per wall-clock
second: a lockstep run makes hundreds of ticks a second, a screen shows a few dozen frames.
The last ground truth is shown when the run ends.

Latching: a client that subscribes to a channel gets its latest message right away (the scene:
built from the latest ground truth), so one that opens late still sees the world description,
the last events, the summary. The message is logged to the channel, so another client already
subscribed to it gets it once more (the protocol has no per-client send).

:meth:`caught_up` says whether every client has subscribed to every channel advertised so far
(the view waits for that a little after the run's end, so that the last channels — the
summary, the end notices — reach a client that wants them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from bus_schemas import codec
from bus_schemas.keys import RunKeys, topic_of
from pushwatch.viz.scene import SceneStream, scene_topic
from pushwatch.viz.scene_schema import SCENE_SCHEMA_NAME, scene_schema_bytes

__all__ = ["SCENE_MAX_HZ", "LiveView", "Sink"]

SCENE_MAX_HZ = 30.0


class Sink(Protocol):
    """Where the channels go: a Foxglove WebSocket server (pushwatch.viz.foxglove_ws)."""

    def add_channel(
        self, topic: str, *, schema_name: str, schema: bytes, schema_encoding: str = ...
    ) -> int: ...

    def log(self, channel_id: int, payload: bytes, log_time_ns: int) -> None: ...


class LiveView:
    def __init__(self, keys: RunKeys, sink: Sink, *, scene_max_hz: float = SCENE_MAX_HZ) -> None:
        self._sink = sink
        self._truth_key = keys.truth
        self._summary_key = keys.summary
        self._scene = SceneStream(keys)
        self._scene_keys = self._scene.keys
        self._scene_gap_ns = int(1e9 / scene_max_hz) if scene_max_hz > 0 else 0
        self._next_scene_ns = 0  # wall clock: no scene before this
        self._truth: bytes | None = None  # the newest ground truth
        self._truth_shown = True  # ... is in the latest scene
        self._channels: dict[str, int] = {}  # key (or the scene's topic) -> channel id
        self._topics: list[str] = []  # as advertised
        self._latest: dict[int, bytes] = {}  # channel id -> its newest message
        self._subscribers: dict[int, set[int]] = {}  # channel id -> client ids
        self._clients: dict[int, set[int]] = {}  # client id -> channel ids
        self.scene_channel = sink.add_channel(
            scene_topic, schema_name=SCENE_SCHEMA_NAME, schema=scene_schema_bytes()
        )
        self._channels[scene_topic] = self.scene_channel
        self._topics.append(scene_topic)
        self.messages = 0  # bus messages logged
        self.scenes = 0  # scenes built and logged
        self.summary_seen = False

    @property
    def topics(self) -> list[str]:
        """The topics advertised so far, in order."""
        return list(self._topics)

    def on_batch(self, batch: Sequence[tuple[str, bytes]], now_ns: int) -> None:
        """Log a burst of bus messages as they arrived at ``now_ns`` (wall clock)."""
        channels, latest, log = self._channels, self._latest, self._sink.log
        scene_keys = self._scene_keys
        for key, payload in batch:
            channel = channels.get(key)
            if channel is None:
                channel = self._open(key)
            latest[channel] = payload
            log(channel, payload, now_ns)
            if key in scene_keys:
                self._scene_input(key, payload, now_ns)
                scene_keys = self._scene_keys = self._scene.keys  # the world names the team
        self.messages += len(batch)

    def on_subscription(self, client: int, channel: int, subscribed: bool, now_ns: int) -> None:
        """A client (un)subscribed; a new subscriber gets the channel's latest message."""
        clients = self._subscribers.setdefault(channel, set())
        mine = self._clients.setdefault(client, set())
        if not subscribed:
            clients.discard(client)
            mine.discard(channel)
            if not mine:
                del self._clients[client]
            return
        clients.add(client)
        mine.add(channel)
        if channel == self.scene_channel:
            if self._truth is not None:
                self._log_scene(self._scene.scene_of(self._truth), now_ns)
        elif channel in self._latest:
            self._sink.log(channel, self._latest[channel], now_ns)

    @property
    def clients(self) -> int:
        """Clients that hold a subscription now."""
        return len(self._clients)

    def caught_up(self) -> bool:
        """Every client that subscribed to anything holds every channel advertised so far."""
        every = set(self._channels.values())
        return all(every <= held for held in self._clients.values())

    def _open(self, key: str) -> int:
        schema = codec.key_schema(key)
        name, data = schema if schema is not None else ("", b"")
        topic = topic_of(key)
        channel = self._sink.add_channel(topic, schema_name=name, schema=data)
        self._channels[key] = channel
        self._topics.append(topic)
        return channel

    def _scene_input(self, key: str, payload: bytes, now_ns: int) -> None:
        if key == self._truth_key:
            self._truth, self._truth_shown = payload, False
            if self._subscribers.get(self.scene_channel) and now_ns >= self._next_scene_ns:
                self._log_scene(self._scene.scene_of(payload), now_ns)  # now: live, not lagged
            return
        if key == self._summary_key:
            self.summary_seen = True
            wanted = self._subscribers.get(self.scene_channel)
            if wanted and self._truth is not None and not self._truth_shown:
                self._log_scene(self._scene.scene_of(self._truth), now_ns)  # the final state
            return
        self._scene.feed(key, payload)  # the world, the watcher's map

    def _log_scene(self, scene: bytes | None, now_ns: int) -> None:
        if scene is None:
            return
        self._truth_shown = True
        self._next_scene_ns = now_ns + self._scene_gap_ns
        self._latest[self.scene_channel] = scene
        self._sink.log(self.scene_channel, scene, now_ns)
        self.scenes += 1
