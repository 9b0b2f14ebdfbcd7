"""The live view draws the run's own team: spares and k pushers labelled by role, as the
recording's scenes are (issue 14). The view is not told the scenario; the run's world
description names the team, and the recorder is told it (the launcher passes the scenario).

Each run is recorded; its messages are then fed to a LiveView in the order a viewer receives
them when nothing is late (everything of a tick before k ahead of the ground truth of k), with
a scene built at every ground truth, and every scene of the recording must be among them, byte
for byte: the live view's team, roles and labels are the recorder's."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from bus_schemas.keys import RunKeys, key_of
from bus_schemas.scenario import resolve
from pushwatch.recording.mcap_reader import iter_messages
from pushwatch.viz.live_view import LiveView
from pushwatch.viz.scene import scene_topic, team_scene_topic
from tests.integration.runs import run, spec_for
from tests.viz.test_live_view import FakeSink


class _Stamped(msgspec.Struct):
    header: _Header


class _Header(msgspec.Struct):
    tick: int


class _Box(msgspec.Struct):
    timestamp: dict[str, int]


def _short(folder: Path, scenario: str) -> Path:
    path = folder / f"{scenario}.toml"
    path.write_text(resolve(scenario).read_text() + "\n[sim]\nmax_time_s = 4.0\n")
    return path


def _scene_stamp(payload: bytes) -> int:
    scene = msgspec.json.decode(payload)
    box = next(e for e in scene["entities"] if e["id"] == "box")
    return int(box["timestamp"]["sec"]) * 1_000_000_000 + int(box["timestamp"]["nsec"])


@pytest.mark.parametrize(
    ("scenario", "labels"),
    [
        ("paper_static_spare", {"spare_1": "spare_1 · spare"}),
        ("paper_static_3pushers", {f"pusher_{i}": f"pusher_{i} · pusher_{i}" for i in (1, 2, 3)}),
    ],
)
def test_live_scenes_equal_the_recorded_ones(
    tmp_path: Path, run_id: str, endpoint: str, scenario: str, labels: dict[str, str]
) -> None:
    recording = tmp_path / "run.mcap"
    spec = spec_for(str(_short(tmp_path, scenario)), run_id, endpoint,
                    recording_path=str(recording))  # fmt: skip
    result = run(spec)
    assert result.summary.ticks == 40, result.stderr
    keys = RunKeys(run_id)
    recorded: list[bytes] = []
    bus: list[tuple[tuple[int, int], str, bytes]] = []
    for msg in iter_messages(recording):
        if msg.topic == scene_topic:
            recorded.append(msg.payload)
            continue
        key = key_of(msg.topic, run_id)
        if key is None:
            continue
        tick = msgspec.json.decode(msg.payload, type=_Stamped).header.tick
        first = -1 if key == keys.world else tick  # the world comes before tick 0
        bus.append(((first, 0 if key == keys.truth else 1), key, msg.payload))
    bus.sort(key=lambda item: item[0])  # stable: arrival order within a tick
    sink = FakeSink()
    view = LiveView(keys, sink, scene_max_hz=0)
    view.on_subscription(1, view.scene_channel, True, 0)
    for _, key, payload in bus:
        view.on_batch([(key, payload)], 0)
    live = {_scene_stamp(p): p for p in sink.on(scene_topic)}
    assert len(recorded) >= 10
    for payload in recorded:
        assert live[_scene_stamp(payload)] == payload
    shown = msgspec.json.decode(recorded[-1])
    texts = {e["id"][6:]: e["texts"][0]["text"] for e in shown["entities"]
             if e["id"].startswith("robot/")}  # fmt: skip
    for robot, text in labels.items():
        assert texts[robot].startswith(text), texts


def test_live_scenes_of_several_teams_equal_the_recorded_ones(
    tmp_path: Path, run_id: str, endpoint: str
) -> None:
    """Each team's scene channel is advertised when its world description comes, and shows
    what the recording's scene of that team shows, byte for byte."""
    recording = tmp_path / "run.mcap"
    spec = spec_for(str(_short(tmp_path, "two_teams")), run_id, endpoint,
                    recording_path=str(recording), placement="composed")  # fmt: skip
    result = run(spec)
    assert result.summary.ticks == 40, result.stderr
    keys = RunKeys(run_id)
    topics = {team: team_scene_topic(team) for team in ("a", "b")}
    recorded: dict[str, list[bytes]] = {topic: [] for topic in topics.values()}
    bus: list[tuple[tuple[int, int], str, bytes]] = []
    for msg in iter_messages(recording):
        if msg.topic in recorded:
            recorded[msg.topic].append(msg.payload)
            continue
        key = key_of(msg.topic, run_id)
        if key is None:
            continue
        tick = msgspec.json.decode(msg.payload, type=_Stamped).header.tick
        first = -1 if key.endswith("/truth/world") else tick  # the worlds come before tick 0
        bus.append(((first, 0 if key.endswith("/truth/state") else 1), key, msg.payload))
    bus.sort(key=lambda item: item[0])
    sink = FakeSink()
    view = LiveView(keys, sink, scene_max_hz=0)
    subscribed: set[int] = set()
    for _, key, payload in bus:
        view.on_batch([(key, payload)], 0)
        for channel, (topic, _, _) in sink.channels.items():
            if topic in recorded and channel not in subscribed:  # a client takes it at once
                view.on_subscription(1, channel, True, 0)
                subscribed.add(channel)
    assert len(subscribed) == 2
    for topic, payloads in recorded.items():
        live = {_scene_stamp(p): p for p in sink.on(topic)}
        assert len(payloads) >= 10, topic
        for payload in payloads:
            assert live[_scene_stamp(payload)] == payload, topic
    assert sink.on(scene_topic) == []  # the run's own keys hold no truth: no scene of its own
