"""iter_messages: log-time order across chunks, key and time filters, unfinished files."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk

from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_reader import is_indexed, iter_messages
from tests.recording.samples import T0_NS, Sent, record, run_messages


def test_filters_by_key_and_half_open_time_window(tmp_path: Path) -> None:
    sent = run_messages(50)
    path = tmp_path / "run.mcap"
    record(path, sent)
    wanted = [sent[1].topic, sent[2].topic]  # two pose topics
    start, end = sent[70].log_time_ns, sent[200].log_time_ns

    got = list(iter_messages(path, keys=wanted, start_ns=start, end_ns=end))

    expected = [s for s in sent if s.topic in wanted and start <= s.log_time_ns < end]
    assert len(expected) > 20
    assert [(m.topic, m.payload) for m in got] == [(s.topic, s.payload) for s in expected]


def test_unknown_key_gives_nothing(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record(path, run_messages(5))
    assert list(iter_messages(path, keys=["/nope"])) == []


def test_log_time_order_even_when_written_out_of_order(tmp_path: Path) -> None:
    """Late arrivals stamped earlier end up in other chunks: the reader merges them."""
    written = [
        Sent("pushwatch/x/sim/clock", f'{{"n":{i}}}'.encode(), T0_NS + t, 0)
        for i, t in enumerate([5, 1, 9, 3, 3, 7, 2, 8, 6, 4, 0] * 20)
    ]
    path = tmp_path / "run.mcap"
    record(path, written, chunk_size=200)  # a handful of messages per chunk, overlapping in time

    got = list(iter_messages(path))

    # Chunk indexes must bound their messages exactly, or seeking readers skip or misorder them.
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
        assert summary is not None and len(summary.chunk_indexes) > 5
        for index in summary.chunk_indexes:
            stream.seek(index.chunk_start_offset + 9)
            records = breakup_chunk(Chunk.read(ReadDataStream(stream)))
            times = [r.log_time for r in records if isinstance(r, Message)]
            assert (index.message_start_time, index.message_end_time) == (min(times), max(times))
    # sorted() is stable, so ties keep file order, which is what the reader promises too.
    expected = sorted(written, key=lambda s: s.log_time_ns)
    assert [(m.log_time_ns, m.payload) for m in got] == [
        (s.log_time_ns, s.payload) for s in expected
    ]


def test_unfinished_file_reads_in_log_time_order_too(tmp_path: Path) -> None:
    written = [
        Sent("pushwatch/x/sim/clock", f'{{"n":{i}}}'.encode(), T0_NS + (i * 7919) % 101, 0)
        for i in range(300)
    ]
    path = tmp_path / "run.mcap"
    record(path, written, chunk_size=300, finish=False)
    assert not is_indexed(path)

    got = list(iter_messages(path, start_ns=T0_NS + 10))

    assert [m.log_time_ns for m in got] == sorted(m.log_time_ns for m in got)
    assert got and all(m.log_time_ns >= T0_NS + 10 for m in got)


def test_schema_names_are_reported(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record(path, [*run_messages(2), Sent("other/raw", b"x", T0_NS + 10**12, 0)])
    names = {m.topic: m.schema_name for m in iter_messages(path)}
    assert names["/sim/clock"] == "pushwatch.ClockTick"
    assert names["/agent/watcher/cmd"] == "pushwatch.WheelCommand"
    assert names["other/raw"] is None


@pytest.mark.parametrize("content", [b"", b"hello", b"\x89MCAP", b"PK\x03\x04" + bytes(100)])
def test_not_mcap_is_a_recording_error_at_call_time(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match="not an MCAP file"):
        iter_messages(path)


def test_missing_file_is_a_recording_error(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="cannot open"):
        iter_messages(tmp_path / "nope.mcap")


def test_corrupt_chunk_in_indexed_file_is_an_error_not_silence(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record(path, run_messages(30), chunk_size=1024)
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    chunk = summary.chunk_indexes[1]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 10] ^= 0xFF  # in its compressed records
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="chunk"):
        list(iter_messages(path))
