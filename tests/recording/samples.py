"""Bus-shaped test messages built from the real contract (types, keys, codec, Sequencer)."""

from __future__ import annotations

import errno
import io
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import msgspec

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from bus_schemas.keys import ROBOTS, RunKeys, topic_of
from pushwatch.recording.log_time import TIME_METADATA
from pushwatch.recording.mcap_reader import iter_messages, read_channels, read_metadata
from pushwatch.recording.mcap_writer import TOPICS_METADATA, RecordingWriter
from pushwatch.recording.topics import read_run_topics

T0_NS = 1_765_500_000_000_000_000  # a wall-clock log time, as the recorder stamps it
TICK_NS = 50_000_000  # 20 Hz control


@dataclass(frozen=True)
class Sent:
    key: str
    payload: bytes
    log_time_ns: int
    publish_time_ns: int

    @property
    def topic(self) -> str:
        """The topic a recording gives the key (``/sim/clock``)."""
        return topic_of(self.key)


def run_messages(ticks: int, run_id: str = "rec-test") -> list[Sent]:
    """A small run: clock, three poses and three wheel commands per tick, and two events."""
    keys = RunKeys(run_id)
    sequencers: dict[str, Sequencer] = {}

    def header(key: str, sender: str, tick: int) -> m.Header:
        sequencer = sequencers.setdefault(key, Sequencer(sender))
        return sequencer.header(tick, tick * TICK_NS)

    out: list[Sent] = []

    def send(key: str, msg: m.Struct, tick: int) -> None:
        log_time = T0_NS + tick * TICK_NS + len(out) * 1000
        out.append(Sent(key, codec.encode(msg), log_time, tick * TICK_NS))

    for tick in range(ticks):
        clock = m.ClockTick(
            header=header(keys.clock, "sim", tick),
            sim_time_ns=tick * TICK_NS,
            control_period_ns=TICK_NS,
            clock="lockstep",
        )
        send(keys.clock, clock, tick)
        for i, robot in enumerate(ROBOTS):
            pose = m.Pose2(x_m=0.1 * tick + i, y_m=-0.05 * tick, theta_rad=0.001 * tick)
            key = keys.pose(robot)
            send(key, m.RobotPose(header=header(key, "sim", tick), robot=robot, pose=pose), tick)
        for robot in ROBOTS:
            key = keys.command(robot)
            cmd = m.WheelCommand(
                header=header(key, robot, tick),
                robot=robot,
                phi_l_radps=1.0 + 0.01 * tick,
                phi_r_radps=1.0 - 0.01 * tick,
            )
            send(key, cmd, tick)
        if tick in (0, ticks - 1):
            key = keys.events("sim")
            event = m.Event(
                header=header(key, "sim", tick),
                kind="start" if tick == 0 else "end",
                source="sim",
                detail="",
            )
            send(key, event, tick)
    return out


def wheel_command(sequencer: Sequencer, tick: int, robot: str = "pusher_l") -> bytes:
    return codec.encode(
        m.WheelCommand(
            header=sequencer.header(tick, tick * TICK_NS),
            robot=robot,
            phi_l_radps=2.0,
            phi_r_radps=2.5,
        )
    )


def write_messages(writer: RecordingWriter, messages: Iterable[Sent]) -> None:
    for sent in messages:
        writer.write(
            sent.key,
            sent.payload,
            log_time_ns=sent.log_time_ns,
            publish_time_ns=sent.publish_time_ns,
        )


def record(
    path: Path,
    messages: Iterable[Sent],
    *,
    metadata: dict[str, dict[str, str]] | None = None,
    chunk_size: int = 4096,
    finish: bool = True,
) -> None:
    """Write a recording file (small chunks by default, so a test file has several)."""
    with open(path, "wb") as stream:
        writer = RecordingWriter(stream, metadata=metadata or {}, chunk_size=chunk_size)
        write_messages(writer, messages)
        if finish:
            writer.finish()


def record_bytes(messages: Iterable[Sent], *, chunk_size: int = 4096) -> bytes:
    stream = io.BytesIO()
    writer = RecordingWriter(stream, metadata={}, chunk_size=chunk_size)
    write_messages(writer, messages)
    writer.finish()
    return stream.getvalue()


def corrupt_chunk(path: Path, which: int = 1) -> int:
    """Flip bytes inside the compressed records of chunk ``which`` (file order) of a finished
    recording, leaving its framing and the summary intact. Returns the chunk's offset."""
    from mcap.reader import make_reader  # tests may import mcap; product code may not

    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda index: index.chunk_start_offset)
    chunk = chunks[which]
    data = bytearray(path.read_bytes())
    end = chunk.chunk_start_offset + chunk.chunk_length
    for at in range(end - 40, end - 10):  # the tail of its zstd frame
        data[at] ^= 0x5A
    path.write_bytes(bytes(data))
    return int(chunk.chunk_start_offset)


class FailingRaw(io.RawIOBase):
    """A file that fills up: it takes ``capacity`` bytes (the last write only in part), then
    every write raises ENOSPC, as a full disk does. ``data`` is what reached the "disk"."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.data = bytearray()
        self.writes = 0  # calls that reached the raw file, failed ones included

    def writable(self) -> bool:
        return True

    def write(self, b: object) -> int:
        self.writes += 1
        view = memoryview(b).cast("B")  # type: ignore[arg-type]
        room = self.capacity - len(self.data)
        if room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        taken = min(room, len(view))
        self.data += view[:taken]
        return taken

    def tell(self) -> int:
        return len(self.data)


# --- files as the recorder wrote them before topics were run-independent (topic = the whole
# key, log time = receive wall time, publish time = header stamp, no pushwatch.topics or
# pushwatch.time record), written with the mcap library's own writer: every reader must still
# read them.


def record_old_style(
    path: Path,
    messages: Iterable[Sent],
    *,
    metadata: dict[str, dict[str, str]] | None = None,
    chunk_size: int = 4096,
) -> None:
    """A recording with whole-key topics, as written before."""
    with open(path, "wb") as stream:
        writer = _OldStyleWriter(stream, metadata or {}, chunk_size)
        for sent in messages:
            writer.add(sent.key, sent.payload, sent.log_time_ns, sent.publish_time_ns)
        writer.finish()


def rewrite_old_style(src: Path, dst: Path) -> None:
    """``src`` (a recording of today) as the recorder would have written it before: every bus
    topic its whole key under the recorded run, log time the receive wall time (today's
    publish time), publish time the header stamp; derived channels and payloads unchanged."""
    run = read_run_topics(src)
    assert run.run_id is not None
    metadata = {
        name: data
        for name, data in read_metadata(src).items()
        if name not in (TOPICS_METADATA, TIME_METADATA)
    }
    specs = {spec.topic: spec for spec in read_channels(src)}
    with open(dst, "wb") as stream:
        writer = _OldStyleWriter(stream, metadata, 64 * 1024)
        for msg in iter_messages(src):
            key = run.key(msg.topic)
            spec = specs[msg.topic]
            if key is None:  # a derived channel
                writer.add_derived(msg.topic, spec.schema_name, spec.schema_data, msg.payload,
                                   msg.publish_time_ns)  # fmt: skip
            else:
                writer.add(key, msg.payload, msg.publish_time_ns, _stamp(msg.payload))
        writer.finish()


class _Stamp(msgspec.Struct):
    stamp_ns: int = 0


class _Stamped(msgspec.Struct):
    header: _Stamp


def _stamp(payload: bytes) -> int:
    try:
        return msgspec.json.decode(payload, type=_Stamped).header.stamp_ns
    except msgspec.DecodeError:
        return 0


class _OldStyleWriter:
    def __init__(
        self, stream: IO[bytes], metadata: dict[str, dict[str, str]], chunk_size: int
    ) -> None:
        from mcap.writer import CompressionType, Writer  # tests may import mcap

        self._writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start()
        for name, data in metadata.items():
            self._writer.add_metadata(name, data)
        self._schemas: dict[tuple[str, bytes], int] = {}
        self._channels: dict[str, int] = {}

    def add(self, key: str, payload: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        channel = self._channels.get(key)
        if channel is None:
            schema = codec.key_schema(key)
            schema_id = 0 if schema is None else self._schema(*schema)
            channel = self._channels[key] = self._writer.register_channel(key, "json", schema_id)
        self._writer.add_message(channel, log_time_ns, payload, publish_time_ns)

    def add_derived(
        self, topic: str, schema_name: str, schema: bytes, payload: bytes, log_time_ns: int
    ) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            schema_id = self._schema(schema_name, schema)
            channel = self._channels[topic] = self._writer.register_channel(
                topic, "json", schema_id
            )
        self._writer.add_message(channel, log_time_ns, payload, log_time_ns)

    def _schema(self, name: str, data: bytes) -> int:
        found = self._schemas.get((name, data))
        if found is None:
            found = self._schemas[(name, data)] = self._writer.register_schema(
                name, "jsonschema", data
            )
        return found

    def finish(self) -> None:
        self._writer.finish()  # type: ignore[no-untyped-call]
