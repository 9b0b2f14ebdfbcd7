"""Issue 3 over the real bus: the main job's recording, replay byte for byte, crash safety."""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import jsonschema
import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from bus_schemas.keys import RunKeys, topic_of
from pushwatch.bus.zenoh_bus import BusConfig, open_bus
from pushwatch.launch.report import RunReport
from pushwatch.recording import is_indexed, iter_messages, read_metadata, recover
from pushwatch.recording.log_time import TIME_METADATA
from pushwatch.recording.mcap_reader import read_channels
from pushwatch.recording.replay import Selection, selected
from tests.integration.runs import pushwatch, recorded_payloads, run, spec_for, wait_until_gone
from tests.recording.samples import rewrite_old_style


@pytest.fixture(scope="module")
def recorded_run(
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[tuple[Path, RunReport]]:
    from tests.conftest import free_port

    folder = tmp_path_factory.mktemp("rec")
    path = folder / "paper_static.mcap"
    run_id = f"test-rec-{free_port()}"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    result = run(spec_for("paper_static", run_id, endpoint, recording_path=str(path)))
    assert result.returncode == 0, result.stderr[-3000:]
    assert wait_until_gone(run_id) == []
    yield path, result.summary


def test_main_job_recording_is_indexed_complete_and_valid(
    recorded_run: tuple[Path, RunReport],
) -> None:
    path, summary = recorded_run
    assert is_indexed(path)
    schemas = {c.topic: c for c in read_channels(path)}
    validators: dict[str, jsonschema.Draft202012Validator] = {}
    counts: dict[str, int] = {}
    for msg in iter_messages(path):
        channel = schemas[msg.topic]
        if channel.topic not in validators:
            validators[channel.topic] = jsonschema.Draft202012Validator(
                json.loads(channel.schema_data)
            )
        validators[channel.topic].validate(json.loads(msg.payload))
        kind = codec.type_for_topic(msg.topic)
        if kind is not None:  # our own channels also decode with the strict decoder
            assert codec.schema_name(kind) == channel.schema_name
            codec.decode(kind, msg.payload)
        counts[msg.topic] = counts.get(msg.topic, 0) + 1
    run_id = summary.run_id
    keys = RunKeys(run_id)
    assert summary.ticks is not None
    ticks = summary.ticks
    assert counts[topic_of(keys.truth)] == ticks + 1  # tick 0 .. final tick, every one recorded
    assert counts[topic_of(keys.command("pusher_l"))] == ticks + 1  # agents answer the last too
    assert counts[topic_of(keys.summary)] == 1
    assert not any(run_id in topic for topic in counts)  # one layout fits every recording
    info = pushwatch("info", str(path), "--json")
    assert info.returncode == 0
    report = json.loads(info.stdout)
    assert report["totals"]["missing"] == 0
    assert report["totals"]["duplicates"] == 0
    meta = read_metadata(path)
    assert meta["run"]["run_id"] == run_id and meta["run"]["seed"] == "0"
    assert meta[TIME_METADATA]["log_time"] == "simulation"
    assert meta[TIME_METADATA]["clock"] == "lockstep"
    assert 'name = "paper_static"' in meta["scenario"]["toml"]
    assert meta["software"]["eclipse-zenoh"].startswith("1.")


def test_log_time_is_simulation_time_so_the_recording_plays_at_1x(
    recorded_run: tuple[Path, RunReport],
) -> None:
    """Foxglove plays by log time: every tick's ground truth is logged at its simulation time
    after the run's start, and the file spans the run's simulated seconds (a lockstep run
    records them in a fraction of that); the receive wall time is the publish time."""
    path, summary = recorded_run
    origin = int(read_metadata(path)[TIME_METADATA]["origin_ns"])
    truths = list(iter_messages(path, keys=["/truth/state"]))
    assert len(truths) == (summary.ticks or 0) + 1
    for msg in truths:
        truth = codec.decode(m.GroundTruth, msg.payload)
        assert msg.log_time_ns == origin + truth.sim_time_ns
    every = list(iter_messages(path))
    log_times = [msg.log_time_ns for msg in every]
    assert log_times == sorted(log_times)  # never back: the file's order is arrival order
    receive = [msg.publish_time_ns for msg in every]
    assert receive == sorted(receive)
    info = json.loads(pushwatch("info", str(path), "--json").stdout)
    assert abs(info["totals"]["duration_s"] - summary.sim_time_s) <= 0.1  # simulated seconds
    assert info["log_time"] == "simulation" and info["clock"] == "lockstep"
    clock = next(c for c in info["channels"] if c["topic"] == "/sim/clock")
    assert abs(clock["rate_hz"] - 10.0) < 0.05  # per simulated second: the control rate


def test_an_older_file_of_the_same_run_reads_the_same(
    recorded_run: tuple[Path, RunReport], tmp_path: Path
) -> None:
    """Recordings written before (whole-key topics, wall-clock log time) still read: info,
    resim, replay's selection, recover."""
    path, summary = recorded_run
    old = tmp_path / "old.mcap"
    rewrite_old_style(path, old)
    assert all(
        c.topic.startswith(f"pushwatch/{summary.run_id}/") or c.topic.startswith("/foxglove/")
        for c in read_channels(old)
    )
    assert recorded_payloads(old, summary.run_id) == recorded_payloads(path, summary.run_id)
    assert recorded_payloads(old, "another-run") == recorded_payloads(path, "another-run") == {}
    info_new, info_old = (
        json.loads(pushwatch("info", str(p), "--json").stdout) for p in (path, old)
    )
    assert info_old["run_id"] == info_new["run_id"] == summary.run_id
    assert info_old["log_time"] == "receive"
    assert info_old["totals"]["messages"] == info_new["totals"]["messages"]
    assert info_old["totals"]["missing"] == info_new["totals"]["missing"] == 0
    resim = pushwatch("resim", str(old), "--json")
    assert resim.returncode == 0, resim.stdout + resim.stderr
    assert json.loads(resim.stdout)["identical"] is True
    new_sel = list(selected(Selection(path, (), None, None), 0))
    old_sel = list(selected(Selection(old, (), None, None), 0))
    assert [(k, m.payload) for m, k in old_sel] == [(k, m.payload) for m, k in new_sel]
    fixed = tmp_path / "fixed.mcap"
    assert not recover(old, fixed).data_lost
    assert recorded_payloads(fixed, summary.run_id) == recorded_payloads(path, summary.run_id)


def test_replay_republishes_exactly_the_recorded_bytes(
    recorded_run: tuple[Path, RunReport], router: str, run_id: str
) -> None:
    """Topics go back to the recorded keys, under the replay's run id."""
    path, summary = recorded_run
    expected = [
        (key, payload)
        for key, payloads in recorded_payloads(path, summary.run_id).items()
        if key.startswith(("agent/", "truth/"))
        for payload in payloads
    ]
    got = asyncio.run(_replay_and_collect(path, router, run_id, len(expected)))
    # Different keys may interleave differently; each key's sequence must be exact.
    for key in {k for k, _ in expected}:
        assert [p for k, p in got if k == key] == [p for k, p in expected if k == key], key


async def _replay_and_collect(
    path: Path, router: str, run_id: str, n: int
) -> list[tuple[str, bytes]]:
    got: list[tuple[str, bytes]] = []
    prefix = f"pushwatch/{run_id}/"
    loop = asyncio.get_running_loop()
    with open_bus(BusConfig(connect=(router,)), loop) as bus:
        bus.subscribe(prefix + "**", lambda k, p: got.append((k.removeprefix(prefix), p)))
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "pushwatch", "replay", str(path), "--connect", router,
            "--run-id", run_id, "--rate", "50", "--keys", "agent/**", "--keys", "truth/**",
        )  # fmt: skip
        try:
            assert await asyncio.wait_for(proc.wait(), 120) == 0
            deadline = time.monotonic() + 10
            while len(got) < n and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
        finally:
            if proc.returncode is None:
                proc.kill()
                await proc.wait()
    return got


def _start_recorder(path: Path, router: str, run_id: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "pushwatch", "record", str(path), "--connect", router, "--run-id", run_id],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip


async def _publish_steadily(router: str, run_id: str, seconds: float, rate_hz: float) -> int:
    """A stand-in publisher: WheelCommands with gap-free seqs at a steady rate."""
    keys = RunKeys(run_id)
    loop = asyncio.get_running_loop()
    seq = Sequencer("watcher")
    sent = 0
    with open_bus(BusConfig(connect=(router,)), loop) as bus:
        alive = asyncio.Event()
        bus.watch_alive(keys.alive("recorder"), lambda _k, up: alive.set() if up else None)
        await asyncio.wait_for(alive.wait(), 30)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            cmd = m.WheelCommand(
                header=seq.header(sent, sent * 1000),
                robot="watcher",
                phi_l_radps=1.0,
                phi_r_radps=2.0,
            )
            bus.put(keys.command("watcher"), codec.encode(cmd))
            sent += 1
            await asyncio.sleep(1.0 / rate_hz)
        await asyncio.sleep(0.3)
    return sent


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signalled_recorder_leaves_a_finalized_file(
    sig: signal.Signals, router: str, run_id: str, tmp_path: Path
) -> None:
    path = tmp_path / "term.mcap"
    proc = _start_recorder(path, router, run_id)
    try:
        sent = asyncio.run(_publish_steadily(router, run_id, 1.5, 200))
        proc.send_signal(sig)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert is_indexed(path)
    assert sum(1 for _ in iter_messages(path)) == sent
    assert proc.stderr is not None
    assert proc.stderr.read().decode().splitlines() == [
        f"pushwatch record: {path}: finished, {sent} messages; stopped by {sig.name}"
    ]


def test_a_killed_recorder_leaves_a_file_recover_makes_whole(
    router: str, run_id: str, tmp_path: Path
) -> None:
    path = tmp_path / "killed.mcap"
    proc = _start_recorder(path, router, run_id)
    try:
        sent = asyncio.run(_publish_steadily(router, run_id, 3.0, 200))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not is_indexed(path)
    fixed = tmp_path / "fixed.mcap"
    report = recover(path, fixed)
    assert is_indexed(fixed)
    kept = [codec.decode(m.WheelCommand, msg.payload).header.seq for msg in iter_messages(fixed)]
    assert kept == list(range(len(kept)))  # a prefix of what was sent, nothing in between lost
    # At most the last chunk is lost: chunks close after 1 s, so at most ~1.5 s of 200 Hz.
    assert sent - len(kept) <= 300, (sent, len(kept), report)
    cli = pushwatch("recover", str(path), "-o", str(tmp_path / "cli.mcap"))
    assert cli.returncode in (0, 3) and is_indexed(tmp_path / "cli.mcap")


def test_resim_reproduces_the_recorded_trajectory_exactly(
    recorded_run: tuple[Path, RunReport],
) -> None:
    path, _ = recorded_run
    result = pushwatch("resim", str(path), "--json")
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads(result.stdout)
    assert report["identical"] is True and report["max_position_error_m"] == 0.0
    assert report["ticks_compared"] > 400


def test_resim_reports_where_a_changed_world_diverges(
    recorded_run: tuple[Path, RunReport], tmp_path: Path
) -> None:
    from bus_schemas.scenario import resolve

    path, _ = recorded_run
    heavier = tmp_path / "heavier_box.toml"
    text = resolve("paper_static").read_text().replace('name = "paper_static"', 'name = "heavier"')
    heavier.write_text(text + "\n[box]\nmass_kg = 14.0\n")
    result = pushwatch("resim", str(path), "--scenario", str(heavier), "--json")
    assert result.returncode == 1
    report = json.loads(result.stdout)
    assert report["identical"] is False and report["first_divergent_tick"] >= 1
    assert report["max_position_error_m"] > 0.0


def test_an_unreachable_router_leaves_no_recording_behind(endpoint: str, tmp_path: Path) -> None:
    path = tmp_path / "never.mcap"
    result = pushwatch("record", str(path), "--run-id", "nobody", "--connect", endpoint)
    assert result.returncode == 2
    assert (
        len(result.stderr.strip().splitlines()) == 1
        and "cannot open Zenoh session" in result.stderr
    )
    assert not path.exists()


def test_a_bad_fault_plan_is_one_line_and_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "plan.toml"
    bad.write_text("rule = 5\n")
    result = pushwatch("record", str(tmp_path / "x.mcap"), "--run-id", "r", "--faults", str(bad))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "plan.toml" in lines[0] and "$.rule" in lines[0]
    assert not (tmp_path / "x.mcap").exists()
