"""recover(): truncated and killed recordings come back indexed, losing at most the last chunk."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk

import pushwatch.recording.mcap_chunked as mcap_chunked
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_reader import is_indexed, iter_messages, read_metadata
from pushwatch.recording.mcap_recover import RECOVERY_METADATA, recover
from tests.recording.samples import Sent, record, run_messages

CHUNK = 2048
REPO = Path(__file__).resolve().parents[2]


def chunk_ends(path: Path) -> list[tuple[int, int]]:
    """Per chunk of a finished file, in file order: (byte its record ends at, messages so far).

    Read with the mcap library, independently of the code under test.
    """
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
        assert summary is not None
        out, total = [], 0
        for index in sorted(summary.chunk_indexes, key=lambda i: i.chunk_start_offset):
            stream.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(stream))
            total += sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            out.append((index.chunk_start_offset + index.chunk_length, total))
    return out


def payloads(path: Path) -> list[bytes]:
    return [m.payload for m in iter_messages(path)]


@pytest.fixture
def finished(tmp_path: Path) -> tuple[Path, list[Sent]]:
    sent = run_messages(60)
    path = tmp_path / "run.mcap"
    record(path, sent, metadata={"run": {"id": "rec-test"}}, chunk_size=CHUNK)
    return path, sent


def test_cut_mid_chunk_keeps_every_complete_chunk(
    tmp_path: Path, finished: tuple[Path, list[Sent]]
) -> None:
    path, sent = finished
    ends = chunk_ends(path)
    assert len(ends) >= 5
    (end_2, kept_2), (end_3, _) = ends[2], ends[3]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: (end_2 + end_3) // 2])  # inside chunk 3 (or its index)
    out = tmp_path / "out.mcap"

    report = recover(cut, out)

    assert is_indexed(out)
    assert not is_indexed(cut)
    assert report.messages == kept_2
    assert payloads(out) == [s.payload for s in sent[:kept_2]]
    assert report.data_lost and report.chunks_dropped == 1 and not report.finished
    assert read_metadata(out)["run"] == {"id": "rec-test"}
    assert read_metadata(out)[RECOVERY_METADATA]["data_lost"] == "true"


def test_cut_at_a_chunk_boundary_loses_nothing_on_disk(
    tmp_path: Path, finished: tuple[Path, list[Sent]]
) -> None:
    path, sent = finished
    end, kept = chunk_ends(path)[3]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:end])
    out = tmp_path / "out.mcap"

    report = recover(cut, out)

    assert payloads(out) == [s.payload for s in sent[:kept]]
    assert not report.data_lost and not report.finished


def test_every_cut_keeps_exactly_the_complete_chunks(
    tmp_path: Path, finished: tuple[Path, list[Sent]]
) -> None:
    path, sent = finished
    data = path.read_bytes()
    ends = chunk_ends(path)
    first = ends[0][0] - 40
    for cut_at in range(first, ends[-1][0] + 200, 173):  # through chunks, indexes and summary
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[:cut_at])
        out = tmp_path / "out.mcap"
        report = recover(cut, out)
        expected = max((n for end, n in ends if end <= cut_at), default=0)
        assert report.messages == expected, cut_at
        assert payloads(out) == [s.payload for s in sent[:expected]], cut_at
        assert is_indexed(out)


def test_finished_file_recovers_whole(tmp_path: Path, finished: tuple[Path, list[Sent]]) -> None:
    path, sent = finished
    out = tmp_path / "out.mcap"
    report = recover(path, out)
    assert report.finished and not report.data_lost
    assert report.messages == len(sent)
    assert [(m.topic, m.payload, m.log_time_ns) for m in iter_messages(out)] == [
        (m.topic, m.payload, m.log_time_ns) for m in iter_messages(path)
    ]
    # schemas survive with their names
    assert {m.schema_name for m in iter_messages(out)} == {
        m.schema_name for m in iter_messages(path)
    }


def test_corrupt_chunk_is_dropped_and_the_rest_kept(
    tmp_path: Path, finished: tuple[Path, list[Sent]]
) -> None:
    path, sent = finished
    ends = chunk_ends(path)
    data = bytearray(path.read_bytes())
    data[ends[1][0] - 20] ^= 0x55  # inside chunk 1's compressed records
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    out = tmp_path / "out.mcap"

    report = recover(bad, out)

    lost = ends[1][1] - ends[0][1]
    assert report.chunks_dropped == 1 and report.data_lost
    assert report.messages == len(sent) - lost
    expected = [s.payload for s in sent[: ends[0][1]] + sent[ends[1][1] :]]
    assert payloads(out) == expected


KILLED_WRITER = textwrap.dedent(
    """
    import os, signal, sys
    sys.path.insert(0, sys.argv[2])
    from pushwatch.recording.mcap_writer import RecordingWriter
    from tests.recording.samples import run_messages, write_messages

    stream = open(sys.argv[1], "wb")
    writer = RecordingWriter(stream, metadata={"run": {"id": "killed"}}, chunk_size=2048)
    write_messages(writer, run_messages(60))
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def test_sigkilled_writer_loses_at_most_the_open_chunk(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    done = subprocess.run(
        [sys.executable, "-c", KILLED_WRITER, str(path), str(REPO)],
        capture_output=True,
        timeout=60,
    )
    assert done.returncode == -signal.SIGKILL, done.stderr.decode()
    sent = run_messages(60)
    assert not is_indexed(path)
    out = tmp_path / "recovered.mcap"

    report = recover(path, out)

    assert is_indexed(out)
    assert not report.finished and not report.data_lost  # chunks were flushed whole
    kept = payloads(out)
    assert kept == [s.payload for s in sent[: len(kept)]]
    smallest = min(31 + len(s.payload) for s in sent)
    assert 0 < len(sent) - len(kept) <= CHUNK // smallest + 1  # at most one chunk's worth
    assert read_metadata(out)["run"] == {"id": "killed"}


@pytest.mark.parametrize("content", [b"", b"garbage" * 10, b"\x89MCAP0\r"])
def test_garbage_raises_and_leaves_nothing(tmp_path: Path, content: bytes) -> None:
    src = tmp_path / "bad.mcap"
    src.write_bytes(content)
    with pytest.raises(RecordingError):
        recover(src, tmp_path / "out.mcap")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.mcap"]


def test_failure_midway_leaves_no_partial_destination_and_keeps_an_old_one(
    tmp_path: Path, finished: tuple[Path, list[Sent]], monkeypatch: pytest.MonkeyPatch
) -> None:
    path, _ = finished
    out = tmp_path / "out.mcap"
    out.write_bytes(b"previous")
    before = sorted(p.name for p in tmp_path.iterdir())

    def fail(*args: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(mcap_chunked._ChunkedWriter, "append", fail)
    with pytest.raises(RecordingError, match="No space left"):
        recover(path, out)

    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert out.read_bytes() == b"previous"


def test_refuses_to_overwrite_its_source(finished: tuple[Path, list[Sent]]) -> None:
    path, _ = finished
    before = path.read_bytes()
    with pytest.raises(RecordingError, match="destination is the source"):
        recover(path, path)
    assert path.read_bytes() == before


def test_missing_destination_directory_is_a_recording_error(
    tmp_path: Path, finished: tuple[Path, list[Sent]]
) -> None:
    path, _ = finished
    with pytest.raises(RecordingError, match="cannot write"):
        recover(path, tmp_path / "no" / "such" / "dir.mcap")
