"""`pushwatch run --view` and `pushwatch replay --view`, watched by a real protocol client.

The client (tests/viz/foxglove_client.py, written against the published spec) connects to the
view, subscribes to every channel it advertises, and reads until the view closes. Every channel
of the run — every topic its recording holds, and ``/foxglove/scene`` — must be advertised with
its JSON Schema, and deliver messages that decode as the channel's type.

Deterministic by design, not by timing: the run (or replay) starts only once the client is
connected — the test holds a liveliness token that the run waits for (`--wait-for tester`, as a
viewer attached from outside would), declared after the client's handshake. A channel whose
message came before the client subscribed (the world description, once at the start) is
latched: the view sends its latest message to a new subscriber. After the run's end the view
stays until the client holds every channel (the last ones, the summary and the end notices,
open last), then closes: the client reads until then.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from bus_schemas import codec
from bus_schemas.keys import RunKeys, relative_key
from bus_schemas.scenario import resolve
from pushwatch.bus.zenoh_bus import BusConfig, open_bus
from pushwatch.launch.spec import command
from pushwatch.recording.mcap_reader import read_channels
from pushwatch.viz.scene import scene_topic
from pushwatch.viz.scene_schema import scene_schema
from tests.conftest import free_port
from tests.integration.runs import RunResult, spec_for, wait_until_gone
from tests.viz.foxglove_client import FoxgloveClient

TESTER = "tester"
TIMEOUT_S = 180


def short_scenario(folder: Path) -> Path:
    """paper_static, 6 s of it: every channel of a run, in a few seconds."""
    path = folder / "short.toml"
    path.write_text(resolve("paper_static").read_text() + "\n[sim]\nmax_time_s = 6.0\n")
    return path


def watch(
    argv: list[str], port: int, endpoint: str, run_id: str
) -> tuple[FoxgloveClient, RunResult]:
    """Start ``argv``, connect the client to its view, then let it start (the tester token)
    and read until the view closes; the process's result once it has exited."""
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
        text=True, start_new_session=True,
    )  # fmt: skip
    client = FoxgloveClient(f"ws://127.0.0.1:{port}")
    try:

        async def session() -> None:
            connected = asyncio.Event()
            client.on_connected = connected.set
            reading = asyncio.ensure_future(client.run())
            await asyncio.wait(
                (asyncio.ensure_future(connected.wait()), reading),
                timeout=TIMEOUT_S, return_when=asyncio.FIRST_COMPLETED,
            )  # fmt: skip
            assert connected.is_set(), "the view never accepted the connection"
            loop = asyncio.get_running_loop()
            with open_bus(BusConfig(connect=(endpoint,)), loop) as bus:
                bus.declare_alive(RunKeys(run_id).alive(TESTER))  # now the run may start
                await asyncio.wait_for(reading, TIMEOUT_S)

        asyncio.run(session())
        out, err = proc.communicate(timeout=TIMEOUT_S)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert not wait_until_gone(run_id), "processes left behind"
    return client, RunResult(proc.returncode, out, err)


def check_every_channel(client: FoxgloveClient, topics: set[str]) -> None:
    """Each topic of the recording advertised live under the same name (so one layout fits
    both) with its schema, received, decoded as its type; the scene valid against Foxglove's
    schema."""
    assert client.subprotocol == "foxglove.sdk.v1"
    assert client.server_info is not None and client.server_info["op"] == "serverInfo"
    advertised = {c["topic"]: c for c in client.channels.values()}
    bus_topics = {t for t in topics if relative_key(t) is not None}
    assert all(t.startswith("/") for t in advertised)  # run-independent: /sim/clock, ...
    assert len(bus_topics) >= 20 and bus_topics | {scene_topic} <= set(advertised)
    for topic in bus_topics:
        channel = advertised[topic]
        kind = codec.type_for_topic(topic)
        assert kind is not None, topic
        assert channel["encoding"] == "json" and channel["schemaEncoding"] == "jsonschema"
        assert channel["schemaName"] == codec.schema_name(kind), topic
        schema = json.loads(channel["schema"])
        assert schema == codec.json_schema(kind), topic
        decoded = client.decoded(topic)
        assert decoded, f"nothing received on {topic}"
        check = jsonschema.Draft202012Validator(schema)
        for payload in (client.messages[topic][0].payload, client.messages[topic][-1].payload):
            check.validate(json.loads(payload))
            codec.decode(kind, payload)  # as a pushwatch receiver reads it
    scene = advertised[scene_topic]
    assert scene["schemaName"] == "foxglove.SceneUpdate"
    assert json.loads(scene["schema"]) == scene_schema()
    scenes = client.decoded(scene_topic)
    assert scenes, "no scene"
    official = jsonschema.Draft202012Validator(scene_schema())
    for update in (scenes[0], scenes[-1]):
        official.validate(update)
    # The last scene shows the run's final state: the last ground truth.
    last_truth = client.decoded("/truth/state")[-1]
    box = next(e for e in scenes[-1]["entities"] if e["id"] == "box")
    stamp = box["timestamp"]["sec"] * 1_000_000_000 + box["timestamp"]["nsec"]
    assert stamp == last_truth["sim_time_ns"]


def live_ticks(client: FoxgloveClient) -> list[int]:
    return [tick["header"]["tick"] for tick in client.decoded("/sim/clock")]


@pytest.mark.parametrize("placement", ["processes", "composed"])
def test_run_view_serves_every_channel_live(
    tmp_path: Path, run_id: str, endpoint: str, placement: Any
) -> None:
    port = free_port()
    recording = tmp_path / "run.mcap"
    spec = spec_for(
        str(short_scenario(tmp_path)), run_id, endpoint, placement=placement,
        recording_path=str(recording), view_port=port, wait_for=(TESTER,),
    )  # fmt: skip
    client, result = watch(command(spec), port, endpoint, run_id)
    assert result.summary.ticks == 60, result.stderr  # the time limit: 6 s at 10 Hz
    assert "pushwatch view: the run ended" in result.stderr
    topics = {c.topic for c in read_channels(recording)}
    check_every_channel(client, topics)
    ticks = live_ticks(client)
    assert ticks == sorted(ticks) and len(ticks) > 1  # the run as it went, in order


def test_replay_view_serves_every_channel_of_the_recording(
    tmp_path: Path, run_id: str, router: str
) -> None:
    recording = tmp_path / "run.mcap"
    spec = spec_for(
        str(short_scenario(tmp_path)), run_id, free_endpoint(), recording_path=str(recording)
    )
    made = subprocess.run(command(spec), capture_output=True, text=True, timeout=TIMEOUT_S)
    assert made.returncode == 1 and recording.exists(), made.stderr  # time limit: not delivered
    port = free_port()
    replayed = f"{run_id}-replay"
    argv = [
        *command(spec)[:3], "replay", str(recording), "--connect", router, "--rate", "4",
        "--view", str(port), "--wait-for", TESTER,
    ]  # fmt: skip
    client, result = watch(argv, port, router, replayed)
    assert result.returncode == 0, result.stderr
    # Replayed under another run id, yet the same topics: the run id is in no topic.
    check_every_channel(client, {c.topic for c in read_channels(recording)})
    assert live_ticks(client)


def free_endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"
