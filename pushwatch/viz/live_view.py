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
The last ground truth is shown when the run ends. A run of several teams has one scene per
team, as its recording does (``/foxglove/team/<name>/scene``, of the team's keys), each
advertised when its team's world description comes.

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
from bus_schemas.keys import RunKeys, team_of_key, topic_of
from pushwatch.viz.scene import SceneStream, scene_topic, team_scene_topic
from pushwatch.viz.scene_schema import SCENE_SCHEMA_NAME, scene_schema_bytes

__all__ = ["SCENE_MAX_HZ", "LiveView", "Sink"]

SCENE_MAX_HZ = 30.0


class Sink(Protocol):
    """Where the channels go: a Foxglove WebSocket server (pushwatch.viz.foxglove_ws)."""

    def add_channel(
        self, topic: str, *, schema_name: str, schema: bytes, schema_encoding: str = ...
    ) -> int: ...

    def log(self, channel_id: int, payload: bytes, log_time_ns: int) -> None: ...


class _SceneLane:
    """One scene channel and what it is built from: a team's keys (the run's, for one team)."""

    def __init__(self, keys: RunKeys, channel: int, topic: str) -> None:
        self.stream = SceneStream(keys, topic=topic)
        self.channel = channel
        self.truth_key = keys.truth
        self.summary_key = keys.summary
        self.next_scene_ns = 0  # wall clock: no scene before this
        self.truth: bytes | None = None  # the newest ground truth
        self.truth_shown = True  # ... is in the latest scene


class LiveView:
    def __init__(self, keys: RunKeys, sink: Sink, *, scene_max_hz: float = SCENE_MAX_HZ) -> None:
        self._sink = sink
        self._run = keys
        self._summary_key = keys.summary
        self._scene_gap_ns = int(1e9 / scene_max_hz) if scene_max_hz > 0 else 0
        self._channels: dict[str, int] = {}  # key (or the scene's topic) -> channel id
        self._topics: list[str] = []  # as advertised
        self._latest: dict[int, bytes] = {}  # channel id -> its newest message
        self._subscribers: dict[int, set[int]] = {}  # channel id -> client ids
        self._clients: dict[int, set[int]] = {}  # client id -> channel ids
        self._lanes: dict[int, _SceneLane] = {}  # scene channel id -> its lane
        self._scene_keys: dict[str, _SceneLane] = {}  # key -> the lane that reads it
        self._teams: set[str] = set()  # the teams whose scene is advertised
        self.scene_channel = self._add_lane(keys, scene_topic).channel
        self.messages = 0  # bus messages logged
        self.scenes = 0  # scenes built and logged
        self.summary_seen = False

    def _add_lane(self, keys: RunKeys, topic: str) -> _SceneLane:
        channel = self._sink.add_channel(
            topic, schema_name=SCENE_SCHEMA_NAME, schema=scene_schema_bytes()
        )
        self._channels[topic] = channel
        self._topics.append(topic)
        lane = _SceneLane(keys, channel, topic)
        self._lanes[channel] = lane
        self._index(lane)
        return lane

    def _index(self, lane: _SceneLane) -> None:
        """The keys the lane's stream reads (the world it has read may name more)."""
        for key in lane.stream.keys:
            self._scene_keys[key] = lane

    def _team_lane(self, key: str) -> _SceneLane | None:
        """A team's first world description in a run of several: its scene channel, now."""
        rel = key[len(self._run.prefix) + 1 :] if key.startswith(self._run.prefix + "/") else ""
        team, rest = team_of_key(rel)
        if not team or team in self._teams or rest != "truth/world":
            return None
        self._teams.add(team)
        return self._add_lane(RunKeys(self._run.run_id, team), team_scene_topic(team))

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
                self._team_lane(key)
            latest[channel] = payload
            log(channel, payload, now_ns)
            if key == self._summary_key:
                self.summary_seen = True
            lane = scene_keys.get(key)
            if lane is not None:
                self._scene_input(lane, key, payload, now_ns)
                self._index(lane)  # the world names the team: its keys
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
        lane = self._lanes.get(channel)
        if lane is not None:
            if lane.truth is not None:
                self._log_scene(lane, lane.stream.scene_of(lane.truth), now_ns)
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

    def _scene_input(self, lane: _SceneLane, key: str, payload: bytes, now_ns: int) -> None:
        wanted = self._subscribers.get(lane.channel)
        if key == lane.truth_key:
            lane.truth, lane.truth_shown = payload, False
            if wanted and now_ns >= lane.next_scene_ns:
                self._log_scene(lane, lane.stream.scene_of(payload), now_ns)  # live, not lagged
            return
        if key == lane.summary_key:
            if wanted and lane.truth is not None and not lane.truth_shown:
                self._log_scene(lane, lane.stream.scene_of(lane.truth), now_ns)  # the final state
            return
        lane.stream.feed(key, payload)  # the world, the watcher's map

    def _log_scene(self, lane: _SceneLane, scene: bytes | None, now_ns: int) -> None:
        if scene is None:
            return
        lane.truth_shown = True
        lane.next_scene_ns = now_ns + self._scene_gap_ns
        self._latest[lane.channel] = scene
        self._sink.log(lane.channel, scene, now_ns)
        self.scenes += 1
