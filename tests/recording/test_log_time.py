"""Log time on the simulation clock: a lockstep recording plays in Foxglove at 1× simulated time.

The recorder is fed bursts as its bulk subscription hands them over (no bus, no clock: the wall
time of each burst is patched), and the file it writes is read back.
"""

from __future__ import annotations

import io
import time
from pathlib import Path

import pytest

from bus_schemas.keys import RunKeys
from pushwatch.nodes.recorder import Recorder
from pushwatch.recording.log_time import MAX_LEAP_NS, TIME_METADATA, SimLogClock
from pushwatch.recording.mcap_reader import iter_messages, read_metadata
from pushwatch.recording.mcap_writer import RecordingWriter
from tests.recording.samples import TICK_NS, run_messages

WALL0 = 1_765_500_000_000_000_000
SECOND = 1_000_000_000


def test_log_time_is_the_wall_time_of_tick_0_plus_the_simulation_time_reached() -> None:
    clock = SimLogClock()
    assert clock.log_time(None, WALL0 - 5) == WALL0 - 5  # before any stamp: as received
    assert clock.log_time(0, WALL0) == WALL0  # tick 0 fixes the origin
    # Lockstep at RTF 50: 1 s of simulation in 20 ms of wall time, log time follows the former.
    assert clock.log_time(SECOND, WALL0 + 20_000_000) == WALL0 + SECOND
    assert clock.log_time(SECOND, WALL0 + 20_000_001) == WALL0 + SECOND  # same tick, same time
    assert clock.log_time(None, WALL0 + 21_000_000) == WALL0 + SECOND  # no stamp: time reached
    assert clock.log_time(0, WALL0 + 22_000_000) == WALL0 + SECOND  # late: when it arrived
    assert clock.log_time(2 * SECOND, WALL0 + 23_000_000) == WALL0 + 2 * SECOND


def test_a_recorder_that_joins_late_starts_at_the_run_s_time() -> None:
    clock = SimLogClock()
    assert clock.log_time(3600 * SECOND, WALL0) == WALL0  # the origin: 1 h before it joined
    assert clock.origin_ns == WALL0 - 3600 * SECOND
    assert clock.log_time(3600 * SECOND + TICK_NS, WALL0 + 1) == WALL0 + TICK_NS


def test_a_stamp_far_ahead_does_not_move_the_recording_into_the_future() -> None:
    clock = SimLogClock()
    clock.log_time(0, WALL0)
    clock.log_time(10 * SECOND, WALL0 + 1)
    assert clock.log_time(2**53, WALL0 + 2) == WALL0 + 10 * SECOND  # forged or broken
    assert clock.log_time(10 * SECOND + MAX_LEAP_NS + 1, WALL0 + 3) == WALL0 + 10 * SECOND
    assert clock.log_time(10 * SECOND + MAX_LEAP_NS, WALL0 + 4) == WALL0 + 10 * SECOND + MAX_LEAP_NS


@pytest.fixture
def wall(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The wall clock the recorder reads, one value per burst (pop from the front)."""
    times: list[int] = []
    monkeypatch.setattr(time, "time_ns", lambda: times.pop(0))  # what the recorder reads
    return times


def test_a_lockstep_recording_spans_its_simulated_seconds_and_keeps_the_receive_time(
    tmp_path: Path, wall: list[int]
) -> None:
    keys = RunKeys("rec-test")
    sent = run_messages(201)  # 10 s of simulation at 20 Hz, one burst per tick
    by_tick: dict[int, list[tuple[str, bytes]]] = {}
    for s in sent:
        by_tick.setdefault(s.publish_time_ns // TICK_NS, []).append((s.key, s.payload))
    path = tmp_path / "run.mcap"
    with open(path, "wb") as stream:
        rec = Recorder(RecordingWriter(stream, metadata={}), keys.summary, clock_key=keys.clock)
        for tick, burst in sorted(by_tick.items()):
            wall.append(WALL0 + tick * 1_000_000)  # RTF 50: a tick every millisecond
            rec.on_batch(burst)
        assert rec.finish() is None

    got = list(iter_messages(path))
    span = got[-1].log_time_ns - got[0].log_time_ns
    assert span == 200 * TICK_NS  # 10 simulated seconds, not the 0.2 s it took
    for msg, s in zip(got, sent, strict=True):  # file order is arrival order
        tick = s.publish_time_ns // TICK_NS
        assert msg.payload == s.payload
        assert msg.log_time_ns == WALL0 + tick * TICK_NS  # a tick's messages share a time
        assert msg.publish_time_ns == WALL0 + tick * 1_000_000  # when it was received
    assert read_metadata(path)[TIME_METADATA] == {
        "log_time": "simulation",
        "origin_ns": str(WALL0),
        "publish_time": "receive wall time",
        "clock": "lockstep",  # from the run's clock ticks
    }


def test_the_time_record_is_on_disk_from_the_first_burst(wall: list[int]) -> None:
    """A recorder killed mid-run leaves a file that still says what its log time is."""
    keys = RunKeys("rec-test")
    stream = io.BytesIO()
    rec = Recorder(
        RecordingWriter(stream, metadata={}), keys.summary, clock_key=keys.clock,
        clock_mode="realtime",
    )  # fmt: skip
    wall.append(WALL0)
    rec.on_batch([(s.key, s.payload) for s in run_messages(1)])
    assert rec.time_written
    assert b"pushwatch.time" in stream.getvalue() and b"realtime" in stream.getvalue()
