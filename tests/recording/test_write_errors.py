"""A write the file refuses (a full disk): the writer stops, the recorder stops, the file stays
recoverable. Deterministic, with a file object that fills up after N bytes (no real disk)."""

from __future__ import annotations

import errno
import io
from pathlib import Path

import pytest

from bus_schemas.keys import RunKeys
from pushwatch.nodes.recorder import Recorder, describe_failure
from pushwatch.recording.mcap_reader import is_indexed, iter_messages
from pushwatch.recording.mcap_recover import recover
from pushwatch.recording.mcap_writer import RecordingWriter, WriterBroken
from pushwatch.viz.scene import SceneStream
from tests.recording.samples import FailingRaw, Sent, run_messages

CAPACITY = 6000  # bytes the "disk" takes: the header, the records outside chunks, a chunk or two
CHUNK = 2048


def fill(writer: RecordingWriter, sent: list[Sent]) -> int:
    """Write until the writer raises; how many writes it took."""
    for i, s in enumerate(sent):
        try:
            writer.write(
                s.key, s.payload, log_time_ns=s.log_time_ns, publish_time_ns=s.publish_time_ns
            )
        except OSError as err:
            assert err.errno == errno.ENOSPC
            return i
    raise AssertionError("the disk never filled")


@pytest.mark.parametrize("buffered", [True, False], ids=["buffered", "raw"])
def test_the_writer_stops_at_the_first_failed_write_and_the_file_recovers(
    buffered: bool, tmp_path: Path
) -> None:
    raw = FailingRaw(CAPACITY)
    stream = io.BufferedWriter(raw) if buffered else raw
    writer = RecordingWriter(stream, metadata={"run": {"id": "x"}}, chunk_size=CHUNK)  # type: ignore[arg-type]
    sent = run_messages(200)
    failed_at = fill(writer, sent)
    assert isinstance(writer.broken, OSError)

    writes = raw.writes
    s = sent[failed_at + 1]
    with pytest.raises(WriterBroken) as broken:  # at once: nothing more is compressed or written
        writer.write(s.key, s.payload, log_time_ns=s.log_time_ns, publish_time_ns=s.publish_time_ns)
    assert broken.value.cause is writer.broken
    with pytest.raises(WriterBroken):
        writer.finish()  # no summary over a data section with a hole in it
    assert raw.writes == writes

    disk = tmp_path / "full.mcap"
    disk.write_bytes(bytes(raw.data))
    assert not is_indexed(disk)
    on_disk = [m.payload for m in iter_messages(disk)]
    assert on_disk == [x.payload for x in sent[: len(on_disk)]] and on_disk
    report = recover(disk, tmp_path / "fixed.mcap")
    assert [m.payload for m in iter_messages(tmp_path / "fixed.mcap")] == on_disk
    assert report.messages == len(on_disk)


def test_the_recorder_stops_recording_and_says_why(tmp_path: Path) -> None:
    keys = RunKeys("rec-test")
    raw = FailingRaw(CAPACITY)
    writer = RecordingWriter(io.BufferedWriter(raw), metadata={}, chunk_size=CHUNK)
    recorder = Recorder(writer, keys.summary, scene=SceneStream(keys))
    batch = [(s.key, s.payload) for s in run_messages(200)]
    for i in range(0, len(batch), 16):
        recorder.on_batch(batch[i : i + 16])  # never raises: the bus goes on
        if recorder.closed:
            break
    assert recorder.failed.is_set() and recorder.closed
    assert isinstance(recorder.failure, OSError) and recorder.failure.errno == errno.ENOSPC
    writes, received = raw.writes, recorder.received
    recorder.on_batch(batch[-16:])  # later bursts are dropped, not written
    assert recorder.finish() is recorder.failure  # and the file is not "finished" over the hole
    assert raw.writes == writes and recorder.received == received
    assert describe_failure(recorder.failure) == "No space left on device (ENOSPC)"


def test_a_failure_while_finishing_is_reported_too(tmp_path: Path) -> None:
    keys = RunKeys("rec-test")
    sent = run_messages(5)
    raw = FailingRaw(10**9)
    recorder = Recorder(RecordingWriter(raw, metadata={}), keys.summary)  # type: ignore[arg-type]
    recorder.on_batch([(s.key, s.payload) for s in sent])
    recorder.writer.flush()  # every message on the "disk"...
    raw.capacity = len(raw.data) + 10  # ...and then no room for the summary
    assert recorder.failure is None
    failure = recorder.finish()
    assert isinstance(failure, OSError) and recorder.failed.is_set()
    disk = tmp_path / "cut.mcap"
    disk.write_bytes(bytes(raw.data))
    assert not is_indexed(disk)
    assert [m.payload for m in iter_messages(disk)] == [s.payload for s in sent]
    assert not recover(disk, tmp_path / "fixed.mcap").data_lost  # only the summary was cut


def test_failures_are_described_in_a_few_words() -> None:
    assert describe_failure(OSError(errno.EIO, "Input/output error")) == (
        "Input/output error (EIO)"
    )
    assert describe_failure(ValueError("too many channels")) == "ValueError: too many channels"
