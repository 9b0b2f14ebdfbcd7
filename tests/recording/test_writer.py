"""RecordingWriter: exact bytes, channels and schemas, metadata, indexes, chunk limits.

The file is checked with the ``mcap`` library's own reader as well as ours, so a mistake that
our reader shares with our writer cannot hide (tests may import mcap; product code may not).
"""

from __future__ import annotations

import io
import json
import struct
from collections import Counter
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader, get_chunk_data_stream

from bus_schemas import codec
from bus_schemas.header import Sequencer
from bus_schemas.keys import topic_of
from pushwatch.recording.mcap_reader import is_indexed, iter_messages, read_channels, read_metadata
from pushwatch.recording.mcap_writer import TOPICS_METADATA, RecordingWriter
from tests.recording.samples import (
    T0_NS,
    Sent,
    record,
    run_messages,
    wheel_command,
    write_messages,
)


def test_round_trip_keeps_exact_bytes_and_times(tmp_path: Path) -> None:
    sent = run_messages(40)
    # Bytes no JSON encoder would produce, on a key of no known type, must survive too.
    sent.append(Sent("pushwatch/rec-test/alive/sim", b"", T0_NS + 10**10, 0))
    sent.append(Sent("elsewhere/raw", bytes(range(256)), T0_NS + 10**10 + 1, 7))
    path = tmp_path / "run.mcap"
    record(path, sent)

    got = list(iter_messages(path))

    assert [(g.topic, g.payload, g.log_time_ns, g.publish_time_ns) for g in got] == [
        (s.topic, s.payload, s.log_time_ns, s.publish_time_ns) for s in sent
    ]
    assert got[-1].topic == "elsewhere/raw"  # a key of no run is its own topic


def test_library_reader_sees_the_same_messages(tmp_path: Path) -> None:
    sent = run_messages(40)
    path = tmp_path / "run.mcap"
    record(path, sent)

    with open(path, "rb") as stream:
        seen = [
            (channel.topic, bytes(message.data), message.log_time, message.publish_time)
            for _, channel, message in make_reader(stream, validate_crcs=True).iter_messages()
        ]

    assert seen == [(s.topic, s.payload, s.log_time_ns, s.publish_time_ns) for s in sent]


def test_one_channel_per_key_and_one_schema_per_type(tmp_path: Path) -> None:
    sent = run_messages(10)
    sent.append(Sent("pushwatch/rec-test/alive/sim", b"", T0_NS + 10**10, 0))
    path = tmp_path / "run.mcap"
    record(path, sent)

    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    topics = [channel.topic for channel in summary.channels.values()]
    assert sorted(topics) == sorted({s.topic for s in sent})
    assert all(channel.message_encoding == "json" for channel in summary.channels.values())

    by_topic = {channel.topic: channel for channel in summary.channels.values()}
    for key in {s.key for s in sent}:
        kind = codec.type_for_key(key)
        channel = by_topic[topic_of(key)]
        if kind is None:
            assert channel.schema_id == 0  # schemaless
            continue
        schema = summary.schemas[channel.schema_id]
        assert schema.name == codec.schema_name(kind)
        assert schema.encoding == "jsonschema"
        assert schema.data == codec.json_schema_bytes(kind)
    names = [schema.name for schema in summary.schemas.values()]
    assert len(names) == len(set(names))  # registered once per type
    kinds = {codec.type_for_key(s.key) for s in sent} - {None}
    assert len(names) == len(kinds)


def test_every_message_validates_against_its_channels_json_schema(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record(path, run_messages(20))
    validators = {
        spec.topic: jsonschema.Draft202012Validator(json.loads(spec.schema_data))
        for spec in read_channels(path)
        if spec.schema_encoding == "jsonschema"
    }
    assert len(validators) >= 4

    checked = 0
    for message in iter_messages(path):
        validators[message.topic].validate(json.loads(message.payload))
        checked += 1
    assert checked > 100

    # ... and the check can fail: a command without wheel speeds is not a WheelCommand.
    cmd_topic = next(topic for topic in validators if topic.endswith("/cmd"))
    bad = json.loads(next(iter_messages(path, keys=[cmd_topic])).payload)
    del bad["phi_l_radps"]
    with pytest.raises(jsonschema.ValidationError):
        validators[cmd_topic].validate(bad)


def test_metadata_round_trip(tmp_path: Path) -> None:
    metadata = {
        "run": {"id": "rec-test", "scenario": "paper_static", "seed": "7"},
        "host": {"name": "büro-1", "empty": ""},
    }
    path = tmp_path / "run.mcap"
    with open(path, "wb") as stream, RecordingWriter(stream, metadata=metadata) as writer:
        writer.write("pushwatch/x/sim/clock", b"{}", log_time_ns=1, publish_time_ns=1)
        writer.add_metadata("verdict", {"success": "true"})

    assert read_metadata(path) == {
        **metadata,
        TOPICS_METADATA: {"form": "run-relative", "run_id": "x"},  # with the first key
        "verdict": {"success": "true"},
    }


def test_topics_are_the_keys_under_the_run_prefix_and_the_run_id_is_metadata(
    tmp_path: Path,
) -> None:
    """One Foxglove layout must fit every recording: no topic may carry the run id."""
    path = tmp_path / "run.mcap"
    with open(path, "wb") as stream, RecordingWriter(stream, metadata={}) as writer:
        writer.write("pushwatch/run-7/sim/clock", b"{}", log_time_ns=1, publish_time_ns=1)
        writer.write("pushwatch/run-7/agent/pusher_l/cmd", b"{}", log_time_ns=2, publish_time_ns=2)
        writer.write("pushwatch/run-7/sim/clock", b"[]", log_time_ns=3, publish_time_ns=3)
        assert writer.run_id == "run-7"

    assert [c.topic for c in read_channels(path)] == ["/sim/clock", "/agent/pusher_l/cmd"]
    assert [c.schema_name for c in read_channels(path)] == [
        "pushwatch.ClockTick",
        "pushwatch.WheelCommand",
    ]
    assert read_metadata(path)[TOPICS_METADATA] == {"form": "run-relative", "run_id": "run-7"}
    assert "run-7" not in "".join(c.topic for c in read_channels(path))


def test_a_recording_holds_one_run() -> None:
    writer = RecordingWriter(io.BytesIO(), metadata={})
    writer.write("pushwatch/a/sim/clock", b"{}", log_time_ns=1, publish_time_ns=1)
    with pytest.raises(ValueError, match="holds one run"):
        writer.write("pushwatch/b/sim/clock", b"{}", log_time_ns=2, publish_time_ns=2)
    writer.write("pushwatch/a/sim/clock", b"{}", log_time_ns=3, publish_time_ns=3)  # still fine


def test_metadata_must_be_strings() -> None:
    with pytest.raises(TypeError):
        RecordingWriter(io.BytesIO(), metadata={"run": {"seed": 7}})  # type: ignore[dict-item]


def test_finished_file_is_indexed_with_right_statistics(tmp_path: Path) -> None:
    sent = run_messages(60)
    path = tmp_path / "run.mcap"
    record(path, sent, chunk_size=2048)

    assert is_indexed(path)
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None
    stats = summary.statistics
    assert stats.message_count == len(sent)
    assert stats.chunk_count == len(summary.chunk_indexes) > 3
    assert stats.channel_count == len(summary.channels) == len({s.key for s in sent})
    assert stats.message_start_time == min(s.log_time_ns for s in sent)
    assert stats.message_end_time == max(s.log_time_ns for s in sent)
    per_topic = Counter(s.topic for s in sent)
    assert {
        summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()
    } == per_topic
    for index in summary.chunk_indexes:
        assert index.compression == "zstd"
        assert index.message_index_offsets  # message indexes written for every chunk
        assert index.message_start_time <= index.message_end_time


def test_message_indexes_point_at_the_messages(tmp_path: Path) -> None:
    """Seeking readers (Foxglove, mcap CLI) use these: every entry must hit its message."""
    path = tmp_path / "run.mcap"
    sent = run_messages(30)
    record(path, sent, chunk_size=2048)

    with open(path, "rb") as stream:
        records = list(StreamReader(stream, emit_chunks=True).records)
    entries = 0
    chunk: Chunk | None = None
    for rec in records:
        if isinstance(rec, Chunk):
            chunk = rec
            data_stream, size = get_chunk_data_stream(rec, validate_crc=True)
            content = data_stream.read(size)
        elif isinstance(rec, MessageIndex):
            assert chunk is not None
            for log_time, offset in rec.records:
                opcode, _, channel_id, _, at_log_time = struct.unpack_from(
                    "<BQHIQ", content, offset
                )
                assert (opcode, channel_id, at_log_time) == (0x05, rec.channel_id, log_time)
                entries += 1
    assert entries == len(sent)


def test_chunks_close_at_size_limit(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    sequencer = Sequencer("pusher_l")
    with (
        open(path, "wb") as stream,
        RecordingWriter(stream, metadata={}, chunk_size=1000) as writer,
    ):
        for i in range(100):  # ~150 B each, 1 ms apart: the size limit decides
            writer.write(
                "pushwatch/x/agent/pusher_l/cmd",
                wheel_command(sequencer, i),
                log_time_ns=T0_NS + i * 10**6,
                publish_time_ns=0,
            )
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    sizes = [index.uncompressed_size for index in summary.chunk_indexes]
    assert len(sizes) >= 10
    assert all(size < 1000 + 200 for size in sizes)


def test_chunks_close_after_one_second_of_log_time(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    sequencer = Sequencer("pusher_l")
    with open(path, "wb") as stream, RecordingWriter(stream, metadata={}) as writer:
        for i in range(35):  # 10 Hz for 3.5 s: far below the size limit
            writer.write(
                "pushwatch/x/agent/pusher_l/cmd",
                wheel_command(sequencer, i),
                log_time_ns=T0_NS + i * 100_000_000,
                publish_time_ns=0,
            )
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    spans = [
        (i.message_start_time - T0_NS, i.message_end_time - T0_NS) for i in summary.chunk_indexes
    ]
    assert len(spans) == 4
    assert all(end - start < 1_000_000_000 for start, end in spans)


def test_completed_chunks_are_on_disk_before_finish(tmp_path: Path) -> None:
    """Crash safety: what a reader sees of a file whose writer is still mid-run (or dead)."""
    path = tmp_path / "run.mcap"
    sent = run_messages(60)
    with open(path, "wb") as stream:  # buffered, as the recorder opens it
        writer = RecordingWriter(stream, metadata={"run": {"id": "x"}}, chunk_size=2048)
        write_messages(writer, sent)

        on_disk = list(iter_messages(path))
        assert not is_indexed(path)
        assert read_metadata(path) == {  # the run id, as soon as its first key is written
            "run": {"id": "x"},
            TOPICS_METADATA: {"form": "run-relative", "run_id": "rec-test"},
        }
        assert 0 < len(on_disk) < len(sent)
        assert len(sent) - len(on_disk) <= 2048 // 100  # only the open chunk is not there yet
        assert [m.payload for m in on_disk] == [s.payload for s in sent[: len(on_disk)]]

        writer.flush()
        assert len(list(iter_messages(path))) == len(sent)
        writer.finish()
    assert is_indexed(path)


def test_an_idle_timer_closes_a_chunk_it_found_open_at_its_last_look(tmp_path: Path) -> None:
    """The timer's clock is not log time (the recorder's log time is simulation time, which a
    lockstep run moves 50 times faster than the wall clock): a chunk closes when two looks in a
    row find the same one open, however little log time it spans."""
    path = tmp_path / "run.mcap"
    with open(path, "wb") as stream, RecordingWriter(stream, metadata={}) as writer:
        assert writer.open_chunk is None
        assert not writer.close_chunk_if_open(None)
        writer.write("pushwatch/x/sim/clock", b"{}", log_time_ns=T0_NS, publish_time_ns=0)
        first_look = writer.open_chunk
        assert first_look is not None
        assert list(iter_messages(path)) == []

        assert writer.close_chunk_if_open(first_look)  # still the same chunk: out it goes
        assert [m.payload for m in iter_messages(path)] == [b"{}"]
        assert writer.open_chunk is None

        writer.write("pushwatch/x/sim/clock", b"[]", log_time_ns=T0_NS + 1, publish_time_ns=0)
        assert writer.open_chunk != first_look  # a new chunk since: the old look closes nothing
        assert not writer.close_chunk_if_open(first_look)
        assert [m.payload for m in iter_messages(path)] == [b"{}"]


def test_writing_after_finish_is_an_error() -> None:
    writer = RecordingWriter(io.BytesIO(), metadata={})
    writer.write("pushwatch/x/sim/clock", b"{}", log_time_ns=1, publish_time_ns=1)
    writer.finish()
    writer.finish()  # idempotent
    with pytest.raises(RuntimeError):
        writer.write("pushwatch/x/sim/clock", b"{}", log_time_ns=2, publish_time_ns=2)


def test_empty_recording_is_valid_and_indexed(tmp_path: Path) -> None:
    path = tmp_path / "empty.mcap"
    record(path, [])
    assert is_indexed(path)
    assert list(iter_messages(path)) == []


def test_raw_unbuffered_stream_gets_every_byte(tmp_path: Path) -> None:
    path = tmp_path / "raw.mcap"
    sent = run_messages(30)
    with open(path, "wb", buffering=0) as stream:
        writer = RecordingWriter(stream, metadata={}, chunk_size=2048)
        for s in sent:
            writer.write(
                s.key, s.payload, log_time_ns=s.log_time_ns, publish_time_ns=s.publish_time_ns
            )
        writer.finish()
    assert is_indexed(path)
    assert [m.payload for m in iter_messages(path)] == [s.payload for s in sent]


def test_a_rejected_message_leaves_the_file_intact(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    key = "pushwatch/x/sim/clock"
    with open(path, "wb") as stream, RecordingWriter(stream, metadata={}) as writer:
        writer.write(key, b"{}", log_time_ns=1, publish_time_ns=1)
        with pytest.raises(struct.error):
            writer.write(key, b"{}", log_time_ns=-5, publish_time_ns=0)
        with pytest.raises(TypeError):
            writer.write(key, "not bytes", log_time_ns=2, publish_time_ns=0)  # type: ignore[arg-type]
        writer.write(key, b"[]", log_time_ns=3, publish_time_ns=3)
    assert [(m.payload, m.log_time_ns) for m in iter_messages(path)] == [(b"{}", 1), (b"[]", 3)]
