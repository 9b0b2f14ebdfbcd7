"""A write the file refuses (a full disk): the writer stops, the file stays recoverable. Deterministic, with a file object that fills up after N bytes (no real disk)."""

from __future__ import annotations

import errno
import io
from pathlib import Path

import pytest

from pushwatch.recording.mcap_reader import is_indexed, iter_messages
from pushwatch.recording.mcap_recover import recover
from pushwatch.recording.mcap_writer import RecordingWriter, WriterBroken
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
