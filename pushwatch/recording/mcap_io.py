"""MCAP files of the bus: the one module of pushwatch that imports ``mcap``.

Writing (:class:`RecordingWriter`) produces chunked, zstd-compressed MCAP with message indexes,
chunk indexes, statistics and a summary, so Foxglove and the ``mcap`` CLI open it directly.

Why the message path does not go through ``mcap.writer.Writer``: the library builds a dataclass
and a dozen ``struct.pack`` calls per message and writes every message-index entry in Python.
That caps it below what a recorder of the whole bus needs. Here a message is one ``struct.pack``
plus two buffer appends, and message indexes are written straight from ``array('Q')`` memory.
Every other record (header, schemas, channels, chunks, metadata, indexes, statistics, footer) is
serialised by the library's own record classes, and all parsing uses them too.

Crash safety: schema, channel and metadata records are written outside chunks and flushed as
soon as they are known; each chunk is flushed to the OS the moment it is complete. A chunk closes
when it reaches ``chunk_size`` bytes or when it holds ``max_chunk_duration_ns`` of log time,
whichever comes first, so after SIGKILL of the writer at most about one second of messages (the
open chunk, still in memory) is missing. :func:`recover` rebuilds a fully indexed file from what
is on disk. Neither SIGKILL nor a crash of Python loses data that the OS already has; surviving a
power cut as well would need an fsync per chunk, which this module does not do.
"""

from __future__ import annotations

import contextlib
import heapq
import io
import os
import struct
import sys
import zlib
from array import array
from collections.abc import Iterator, Sequence
from importlib.metadata import PackageNotFoundError, version
from operator import itemgetter
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal, NamedTuple

import msgspec
import zstandard
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import get_chunk_data_stream
from mcap.summary import Summary
from mcap.writer import LIBRARY_IDENTIFIER

from bus_schemas import codec

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_MAX_CHUNK_DURATION_NS",
    "MESSAGE_ENCODING",
    "SCHEMA_ENCODING",
    "ChannelSpec",
    "RecordedMessage",
    "RecordingError",
    "RecordingWriter",
    "RecoverReport",
    "is_indexed",
    "iter_messages",
    "read_channels",
    "read_metadata",
    "recover",
]

MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"

# What a SIGKILL can cost is the open chunk, so chunks close at whichever limit comes first:
# 128 KiB, or 1 s of log time. A realtime run (20 Hz control, 72 lidar rays, ~16 messages a
# tick) produces ~110 kB/s of records, so there the time limit decides: at most ~1 s is at risk.
# A lockstep run goes many times faster than real time and fills 128 KiB in well under a
# second. Chunks of this size still compress ~5:1 and cost nothing measurable per message
# (benchmarks/bench_recording_io.py prints the figures).
DEFAULT_CHUNK_SIZE = 128 * 1024
DEFAULT_MAX_CHUNK_DURATION_NS = 1_000_000_000
# zstd level 1: on our JSON it compresses as well as level 3 at twice the speed.
_ZSTD_LEVEL = 1

_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, record length
# opcode, record length, channel id, sequence, log time, publish time: one message record's head
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
# The opcode as a plain int: packing the IntEnum member costs ~0.3 µs a message (its lookup and
# its conversion), more than the rest of the struct.pack.
_MESSAGE_OPCODE = int(Opcode.MESSAGE)
_MESSAGE_FIELDS = struct.Struct("<HIQQ")
_MESSAGE_FIELDS_SIZE = _MESSAGE_FIELDS.size  # 22
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, length, channel id, entries length
_FOOTER_SIZE = _RECORD_HEAD.size + 8 + 8 + 4
_UNARMED = -1  # chunk deadline before the chunk's first message has set it
_MAX_ID = 0xFFFF  # schema and channel ids are uint16 in MCAP
# Record bodies longer than this are not believed (garbage lengths must not allocate gigabytes).
_MAX_RECORD_BYTES = 1 << 31
_BIG_ENDIAN = sys.byteorder == "big"


def _library_name() -> str:
    try:
        ours = version("pushwatch")
    except PackageNotFoundError:
        ours = "0.0.0"
    return f"pushwatch/{ours}; {LIBRARY_IDENTIFIER}"


class RecordingError(Exception):
    """A recording that cannot be read: missing, not MCAP, or corrupt. The message is one line."""


class RecordedMessage(msgspec.Struct, frozen=True, gc=False):
    topic: str
    schema_name: str | None  # None on a schemaless channel
    payload: bytes
    log_time_ns: int
    publish_time_ns: int


class ChannelSpec(msgspec.Struct, frozen=True):
    """One channel of a file with its schema (empty name/encoding/data when schemaless)."""

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes


class RecoverReport(msgspec.Struct, frozen=True):
    source: str
    destination: str
    finished: bool  # the source's data section was complete (its writer called finish)
    messages: int  # messages kept
    chunks: int  # complete, valid chunks read
    chunks_dropped: int  # partial or corrupt chunks that were discarded
    messages_dropped: int  # messages known to be discarded (e.g. of an unknown channel)
    bytes_dropped: int  # bytes of the data section that could not be used
    problems: list[str]

    @property
    def data_lost(self) -> bool:
        return self.chunks_dropped > 0 or self.messages_dropped > 0 or self.bytes_dropped > 0


# --------------------------------------------------------------------------------------------
# writing


class _Slot:
    """Per-channel state of the writer: its id and the open chunk's index (time, offset, ...)."""

    __slots__ = ("channel_id", "index")

    def __init__(self, channel_id: int) -> None:
        self.channel_id = channel_id
        self.index = array("Q")


def _record_bytes(record: Any) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    data: bytes = builder.end()  # type: ignore[no-untyped-call]
    return data


class _ChunkedWriter:
    """Low-level MCAP writer: ids in, bytes out. Not thread-safe (one writer, one thread)."""

    def __init__(self, stream: IO[bytes], *, chunk_size: int, max_chunk_duration_ns: int) -> None:
        if chunk_size <= 0 or max_chunk_duration_ns <= 0:
            raise ValueError("chunk_size and max_chunk_duration_ns must be positive")
        self._out = stream
        self._pos = _initial_position(stream)
        self._chunk_size = chunk_size
        self._max_age_ns = max_chunk_duration_ns
        self._deadline_ns = _UNARMED
        self._buf = bytearray()
        self._compressor = zstandard.ZstdCompressor(level=_ZSTD_LEVEL)
        self._slots: list[_Slot] = []
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._start_ns = 0
        self._end_ns = 0
        self._finished = False
        self._write(_MAGIC + _record_bytes(Header(profile="", library=_library_name())))
        self._out.flush()

    # --- registration and metadata: written outside chunks, flushed at once (crash safety)
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._check_open()
        schema_id = len(self._schemas) + 1
        if schema_id > _MAX_ID:
            raise ValueError("too many schemas for one MCAP file")
        schema = Schema(id=schema_id, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._write_now(_record_bytes(schema))
        return schema_id

    def add_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> _Slot:
        self._check_open()
        channel_id = len(self._channels) + 1
        if channel_id > _MAX_ID:
            raise ValueError("too many channels for one MCAP file")
        if schema_id > len(self._schemas):
            raise ValueError(f"unknown schema id {schema_id}")
        channel = Channel(
            id=channel_id,
            topic=topic,
            message_encoding=message_encoding,
            metadata=_str_dict(metadata),
            schema_id=schema_id,
        )
        self._channels.append(channel)
        slot = _Slot(channel_id)
        self._slots.append(slot)
        self._write_now(_record_bytes(channel))
        return slot

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._check_open()
        record = _record_bytes(Metadata(name=name, metadata=_str_dict(data)))
        self._metadata_indexes.append(
            MetadataIndex(offset=self._pos, length=len(record), name=name)
        )
        self._write_now(record)

    def add_attachment(self, attachment: Attachment) -> None:
        self._check_open()
        record = _record_bytes(attachment)
        index = AttachmentIndex(
            offset=self._pos,
            length=len(record),
            log_time=attachment.log_time,
            create_time=attachment.create_time,
            data_size=len(attachment.data),
            name=attachment.name,
            media_type=attachment.media_type,
        )
        self._attachment_indexes.append(index)
        self._write_now(record)

    # --- the hot path
    def append(self, slot: _Slot, payload: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        if log_time_ns >= self._deadline_ns:
            self._roll(log_time_ns)
        # Packing first checks every number (uint64 times) before anything is changed.
        head = _MESSAGE_HEAD.pack(
            _MESSAGE_OPCODE,
            _MESSAGE_FIELDS_SIZE + len(payload),
            slot.channel_id,
            0,  # MCAP's publisher sequence: the bus header carries the real one
            log_time_ns,
            publish_time_ns,
        )
        buf = self._buf
        offset = len(buf)
        buf += head
        try:
            buf += payload
        except TypeError:  # not bytes-like: leave the chunk as it was
            del buf[offset:]
            raise
        index = slot.index
        index.append(log_time_ns)
        index.append(offset)
        if len(buf) >= self._chunk_size:
            self.close_chunk()

    def _roll(self, log_time_ns: int) -> None:
        """The first message of a chunk arms its deadline; a message past it closes the chunk."""
        self._check_open()
        if self._buf:
            self.close_chunk()
        self._deadline_ns = log_time_ns + self._max_age_ns

    def close_chunk(self) -> None:
        """Compress and write the open chunk with its message indexes, then flush to the OS."""
        self._deadline_ns = _UNARMED
        if not self._buf:
            return
        used = [slot for slot in self._slots if slot.index]
        start_ns = min(min(slot.index[0::2]) for slot in used)
        end_ns = max(max(slot.index[0::2]) for slot in used)
        records = self._buf
        chunk = Chunk(
            compression="zstd",
            data=self._compressor.compress(records),
            message_start_time=start_ns,
            message_end_time=end_ns,
            uncompressed_crc=zlib.crc32(records),
            uncompressed_size=len(records),
        )
        chunk_bytes = _record_bytes(chunk)
        chunk_offset = self._pos
        index_offsets: dict[int, int] = {}
        index_parts: list[bytes] = []
        index_pos = chunk_offset + len(chunk_bytes)
        for slot in used:
            part = _message_index_bytes(slot)
            index_offsets[slot.channel_id] = index_pos
            index_pos += len(part)
            index_parts.append(part)
            count = len(slot.index) // 2
            self._channel_counts[slot.channel_id] = (
                self._channel_counts.get(slot.channel_id, 0) + count
            )
            self._message_count += count
            slot.index = array("Q")
        index_bytes = b"".join(index_parts)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start_ns,
                message_end_time=end_ns,
                chunk_start_offset=chunk_offset,
                chunk_length=len(chunk_bytes),
                message_index_offsets=index_offsets,
                message_index_length=len(index_bytes),
                compression=chunk.compression,
                compressed_size=len(chunk.data),
                uncompressed_size=chunk.uncompressed_size,
            )
        )
        first_chunk = len(self._chunk_indexes) == 1
        self._start_ns = start_ns if first_chunk else min(self._start_ns, start_ns)
        self._end_ns = max(self._end_ns, end_ns)
        self._buf = bytearray()
        self._write(chunk_bytes)
        self._write_now(index_bytes)

    def flush(self) -> None:
        """Close the open chunk (if any) and flush: everything so far survives a crash."""
        self._check_open()
        self.close_chunk()
        self._out.flush()

    def close_chunk_if_older(self, now_ns: int) -> bool:
        """Close the open chunk if it has been open past its deadline (for an idle timer)."""
        if self._buf and self._deadline_ns != _UNARMED and now_ns >= self._deadline_ns:
            self.flush()
            return True
        return False

    def finish(self) -> None:
        """Close the open chunk and write the data end, the summary and the footer."""
        if self._finished:
            return
        self.close_chunk()
        self._write(_record_bytes(DataEnd(data_section_crc=0)))
        summary_start = self._pos
        summary, summary_offset_start = self._summary(summary_start)
        footer_prefix = _RECORD_HEAD.pack(Opcode.FOOTER, 8 + 8 + 4) + struct.pack(
            "<QQ", summary_start, summary_offset_start
        )
        crc = zlib.crc32(footer_prefix, zlib.crc32(summary))
        footer = Footer(
            summary_start=summary_start,
            summary_offset_start=summary_offset_start,
            summary_crc=crc,
        )
        self._write(summary + _record_bytes(footer) + _MAGIC)
        self._out.flush()
        self._finished = True

    def _summary(self, summary_start: int) -> tuple[bytes, int]:
        statistics = Statistics(
            attachment_count=len(self._attachment_indexes),
            channel_count=len(self._channels),
            channel_message_counts=dict(self._channel_counts),
            chunk_count=len(self._chunk_indexes),
            message_count=self._message_count,
            metadata_count=len(self._metadata_indexes),
            message_start_time=self._start_ns,
            message_end_time=self._end_ns,
            schema_count=len(self._schemas),
        )
        groups: list[tuple[Opcode, Sequence[Any]]] = [
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [statistics]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []
        for opcode, records in groups:
            group_start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + group_start,
                    group_length=builder.count - group_start,
                )
            )
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        data: bytes = builder.end()  # type: ignore[no-untyped-call]
        return data, summary_offset_start

    @property
    def message_count(self) -> int:
        return self._message_count + sum(len(slot.index) // 2 for slot in self._slots)

    @property
    def bytes_written(self) -> int:
        return self._pos

    def _check_open(self) -> None:
        if self._finished:
            raise RuntimeError("the recording is finished")

    def _write_now(self, data: bytes) -> None:
        self._write(data)
        self._out.flush()

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            # A raw (unbuffered) stream may take only part of it (None: nothing, try again).
            written = self._out.write(view)
            view = view[written or 0 :]
        self._pos += len(data)


def _initial_position(stream: IO[bytes]) -> int:
    """Offsets in MCAP count from the file's start; a pipe has no position and starts at 0."""
    try:
        return stream.tell()
    except (OSError, ValueError, io.UnsupportedOperation):
        return 0


def _message_index_bytes(slot: _Slot) -> bytes:
    entries = slot.index
    if _BIG_ENDIAN:
        entries = array("Q", entries)
        entries.byteswap()
    body = entries.tobytes()
    return (
        _MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + len(body), slot.channel_id, len(body))
        + body
    )


def _str_dict(data: dict[str, str]) -> dict[str, str]:
    for key, value in data.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(f"MCAP metadata must map str to str, got {key!r}: {value!r}")
    return dict(data)


class RecordingWriter:
    """Writes bus messages to MCAP: one channel per key, one JSON Schema per message type.

    Not thread-safe: the recorder must call it from one thread (or under one lock). The stream
    is not closed by :meth:`finish`. Call :meth:`close_chunk_if_older` from an idle timer if the
    bus can go quiet, so an open chunk does not wait for the next message to be written.
    """

    def __init__(
        self,
        stream: IO[bytes],
        *,
        metadata: dict[str, dict[str, str]],
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        max_chunk_duration_ns: int = DEFAULT_MAX_CHUNK_DURATION_NS,
    ) -> None:
        self._writer = _ChunkedWriter(
            stream, chunk_size=chunk_size, max_chunk_duration_ns=max_chunk_duration_ns
        )
        self._slots: dict[str, _Slot] = {}
        self._schema_ids: dict[type[Any], int] = {}
        self._explicit_schema_ids: dict[tuple[str, str, bytes], int] = {}  # see add_channel
        for name, data in metadata.items():
            self._writer.add_metadata(name, data)

    def write(self, key: str, payload: bytes, *, log_time_ns: int, publish_time_ns: int) -> None:
        """Record one message with its exact bytes; the first message of a key opens a channel."""
        slot = self._slots.get(key)
        if slot is None:
            slot = self._open_channel(key)
        self._writer.append(slot, payload, log_time_ns, publish_time_ns)

    def _open_channel(self, key: str) -> _Slot:
        kind = codec.type_for_key(key)
        schema_id = 0
        if kind is not None:
            schema_id = self._schema_ids.get(kind, 0)
            if schema_id == 0:
                schema_id = self._writer.add_schema(
                    codec.schema_name(kind), SCHEMA_ENCODING, codec.json_schema_bytes(kind)
                )
                self._schema_ids[kind] = schema_id
        slot = self._writer.add_channel(key, MESSAGE_ENCODING, schema_id, {})
        self._slots[key] = slot
        return slot

    # --- derived channels (analysis, pushwatch/recording/foxglove.py): a schema of their own
    def add_channel(
        self,
        topic: str,
        *,
        schema_name: str,
        schema_data: bytes,
        schema_encoding: str = SCHEMA_ENCODING,
        message_encoding: str = MESSAGE_ENCODING,
    ) -> None:
        """Open a channel with an explicit schema (not one of the bus contract's types).

        Then :meth:`write` to ``topic`` as to any key. A schema of the same name, encoding and
        bytes is registered once. Raises ValueError if ``topic`` already has a channel.
        """
        if topic in self._slots:
            raise ValueError(f"channel {topic!r} is already open")
        if not schema_name:
            raise ValueError("a derived channel needs a schema name")
        key = (schema_name, schema_encoding, bytes(schema_data))
        schema_id = self._explicit_schema_ids.get(key)
        if schema_id is None:
            schema_id = self._explicit_schema_ids[key] = self._writer.add_schema(*key)
        self._slots[topic] = self._writer.add_channel(topic, message_encoding, schema_id, {})

    def has_channel(self, topic: str) -> bool:
        return topic in self._slots

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def flush(self) -> None:
        """Write out the open chunk now (e.g. before a planned risky step)."""
        self._writer.flush()

    def close_chunk_if_older(self, now_ns: int) -> bool:
        """Write out the open chunk if it is older than ``max_chunk_duration_ns`` at ``now_ns``."""
        return self._writer.close_chunk_if_older(now_ns)

    def finish(self) -> None:
        """Write the summary and indexes. Idempotent; the stream stays open."""
        self._writer.finish()

    @property
    def message_count(self) -> int:
        return self._writer.message_count

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the stream so far (the open chunk is not counted)."""
        return self._writer.bytes_written

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.finish()
            return
        # Still try to leave an indexed file behind; the original error is what matters.
        with contextlib.suppress(Exception):
            self.finish()


# --------------------------------------------------------------------------------------------
# reading


class _CorruptRecord(Exception):
    """A record whose framing is intact but whose content is not (recover skips it)."""


class _ExactBytes(io.BytesIO):
    """Makes the library's record parsers strict: a field running past its record is an error.

    ``mcap.data_stream.ReadDataStream`` accepts short reads silently, which would turn a cut or
    garbled record into a shorter, wrong one instead of an error.
    """

    def __init__(self, body: bytes) -> None:
        super().__init__(body)
        self._length = len(body)

    def read(self, size: int | None = -1, /) -> bytes:
        # Checked before reading: a garbled length may be far beyond what memory can hold.
        if size is not None and size >= 0 and size > self._length - self.tell():
            raise _CorruptRecord("a field runs past the end of its record")
        return super().read(size)


def _parse(kind: Any, body: bytes) -> Any:
    """Parse one record body with the library's parser for ``kind`` (Schema, Chunk, ...)."""
    try:
        return kind.read(ReadDataStream(_ExactBytes(body)))
    except _CorruptRecord:
        raise
    except (McapError, struct.error, UnicodeDecodeError, ValueError, OverflowError) as err:
        raise _CorruptRecord(f"unreadable {kind.__name__} record ({err})") from None


class _RawMessage(NamedTuple):
    log_time_ns: int
    publish_time_ns: int
    channel_id: int
    payload: bytes


_by_log_time = itemgetter(0)


class _Batch(NamedTuple):
    """Messages of one chunk (or one message written outside chunks), in file order."""

    messages: list[_RawMessage]
    from_chunk: bool


class _Dropped(NamedTuple):
    offset: int
    size: int
    opcode: int
    reason: str


_Item = Schema | Channel | Metadata | Attachment | _Batch | _Dropped


def _chunk_content(chunk: Chunk) -> bytes:
    """The chunk's records, decompressed and checked against its size and CRC."""
    if chunk.uncompressed_size > _MAX_RECORD_BYTES:
        raise _CorruptRecord(f"chunk claims {chunk.uncompressed_size} bytes uncompressed")
    try:
        if chunk.compression == "zstd":
            records: bytes = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size
            )
        elif chunk.compression == "":
            records = chunk.data
        else:  # lz4 and whatever else the library knows
            stream, length = get_chunk_data_stream(chunk)
            records = stream.read(length)
    except (zstandard.ZstdError, McapError, RuntimeError, ValueError, MemoryError) as err:
        raise _CorruptRecord(f"chunk does not decompress ({err})") from None
    if len(records) != chunk.uncompressed_size:
        raise _CorruptRecord("chunk decompresses to the wrong size")
    if chunk.uncompressed_crc and zlib.crc32(records) != chunk.uncompressed_crc:
        raise _CorruptRecord("chunk CRC mismatch")
    return records


def _split_chunk(records: bytes) -> tuple[list[_RawMessage], list[Schema | Channel]]:
    """Messages and schema/channel definitions inside one decompressed chunk."""
    messages: list[_RawMessage] = []
    definitions: list[Schema | Channel] = []
    unpack_head = _RECORD_HEAD.unpack_from
    unpack_fields = _MESSAGE_FIELDS.unpack_from
    head_size = _RECORD_HEAD.size
    pos, end = 0, len(records)
    while pos < end:
        if pos + head_size > end:
            raise _CorruptRecord("chunk ends inside a record")
        opcode, length = unpack_head(records, pos)
        body = pos + head_size
        pos = body + length
        if pos > end:
            raise _CorruptRecord("chunk ends inside a record")
        if opcode == Opcode.MESSAGE:
            if length < _MESSAGE_FIELDS_SIZE:
                raise _CorruptRecord("message record too short")
            channel_id, _, log_time, publish_time = unpack_fields(records, body)
            payload = records[body + _MESSAGE_FIELDS_SIZE : pos]
            messages.append(_RawMessage(log_time, publish_time, channel_id, payload))
        elif opcode == Opcode.SCHEMA:
            definitions.append(_parse(Schema, records[body:pos]))
        elif opcode == Opcode.CHANNEL:
            definitions.append(_parse(Channel, records[body:pos]))
    return messages, definitions


class _Stop(NamedTuple):
    reason: Literal["data_end", "footer", "eof", "truncated"]
    offset: int
    opcode: int | None  # of the partial record when truncated, if at least one byte is left


class _Scanner:
    """Walks the top-level records of a possibly truncated file; ``stop`` says why it ended."""

    def __init__(self, stream: IO[bytes], size: int) -> None:
        self._stream = stream
        self._size = size
        self.stop: _Stop | None = None

    def __iter__(self) -> Iterator[tuple[int, int, bytes]]:
        """Yields (offset, opcode, body) up to the data end, the end, or a partial record."""
        stream, size = self._stream, self._size
        head_size = _RECORD_HEAD.size
        pos = len(_MAGIC)
        stream.seek(pos)
        while True:
            if pos == size:
                self.stop = _Stop("eof", pos, None)
                return
            head = stream.read(head_size)
            if len(head) < head_size:
                self.stop = _Stop("truncated", pos, head[0] if head else None)
                return
            opcode, length = _RECORD_HEAD.unpack(head)
            if length > min(size - pos - head_size, _MAX_RECORD_BYTES):
                self.stop = _Stop("truncated", pos, opcode)
                return
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                self.stop = _Stop("data_end" if opcode == Opcode.DATA_END else "footer", pos, None)
                return
            body = stream.read(length)
            if len(body) < length:  # the file shrank while we read it
                self.stop = _Stop("truncated", pos, opcode)
                return
            yield pos, opcode, body
            pos += head_size + length


_TOP_LEVEL_KINDS: dict[int, Any] = {
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.METADATA: Metadata,
    Opcode.ATTACHMENT: Attachment,
}


def _linear_items(scanner: _Scanner, *, tolerant: bool) -> Iterator[_Item]:
    """Everything a linear read can use, in file order. Corrupt records raise unless tolerant."""
    for offset, opcode, body in scanner:
        try:
            if opcode == Opcode.CHUNK:
                messages, definitions = _split_chunk(_chunk_content(_parse(Chunk, body)))
                yield from definitions
                yield _Batch(messages, True)
            elif opcode == Opcode.MESSAGE:
                yield _Batch(_split_chunk(_RECORD_HEAD.pack(opcode, len(body)) + body)[0], False)
            elif opcode in _TOP_LEVEL_KINDS:
                yield _parse(_TOP_LEVEL_KINDS[opcode], body)
            # everything else (header, indexes, unknown records) is derived or ignorable
        except _CorruptRecord as err:
            if not tolerant:
                raise RecordingError(
                    f"corrupt {_opcode_name(opcode)} at byte {offset}: {err}"
                ) from None
            yield _Dropped(offset, _RECORD_HEAD.size + len(body), opcode, str(err))


def _opcode_name(opcode: int | None) -> str:
    try:
        return "record" if opcode is None else Opcode(opcode).name.lower().replace("_", " ")
    except ValueError:
        return f"record (opcode {opcode:#04x})"


class _File:
    """An open recording: validated magic, known size, summary read on demand."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        try:
            self.stream: IO[bytes] = open(self.path, "rb")  # noqa: SIM115 (closed by close())
        except OSError as err:
            raise RecordingError(f"{self.path}: cannot open: {err.strerror or err}") from None
        try:
            self.size = os.fstat(self.stream.fileno()).st_size
            if self.stream.read(len(_MAGIC)) != _MAGIC:
                raise RecordingError(f"{self.path}: not an MCAP file (bad magic)")
        except OSError as err:
            self.close()
            raise RecordingError(f"{self.path}: cannot read: {err.strerror or err}") from None
        except RecordingError:
            self.close()
            raise
        self._summary: Summary | None = None
        self._summary_loaded = False

    def close(self) -> None:
        self.stream.close()

    def __enter__(self) -> _File:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def summary(self) -> Summary | None:
        """The summary if the file has an intact one with consistent chunk indexes, else None."""
        if not self._summary_loaded:
            self._summary = _load_summary(self.stream, self.size)
            self._summary_loaded = True
        return self._summary

    def read_at(self, offset: int, length: int) -> bytes:
        self.stream.seek(offset)
        data = self.stream.read(length)
        if len(data) != length:
            raise RecordingError(f"{self.path}: index points past the end of the file")
        return data


def _load_summary(stream: IO[bytes], size: int) -> Summary | None:
    tail = len(_MAGIC) + _FOOTER_SIZE
    if size < len(_MAGIC) + tail:
        return None
    stream.seek(size - tail)
    footer = stream.read(tail)
    if footer[-len(_MAGIC) :] != _MAGIC:
        return None
    opcode, length = _RECORD_HEAD.unpack_from(footer)
    if opcode != Opcode.FOOTER or length != _FOOTER_SIZE - _RECORD_HEAD.size:
        return None
    summary_start, _, crc = struct.unpack_from("<QQI", footer, _RECORD_HEAD.size)
    if not len(_MAGIC) <= summary_start <= size - tail:
        return None
    if crc:
        # The footer's CRC covers the summary and the footer up to the CRC field.
        stream.seek(summary_start)
        if zlib.crc32(stream.read(size - len(_MAGIC) - 4 - summary_start)) != crc:
            return None
    try:
        stream.seek(0)
        summary: Summary | None = make_reader(stream).get_summary()
    except (McapError, struct.error, UnicodeDecodeError, ValueError):
        return None
    if summary is None or summary.statistics is None:
        return None
    if any(
        index.chunk_start_offset + index.chunk_length > summary_start
        for index in summary.chunk_indexes
    ):
        return None
    return summary


def _indexed(summary: Summary | None) -> bool:
    if summary is None or summary.statistics is None:
        return False
    stats = summary.statistics
    if len(summary.chunk_indexes) != stats.chunk_count:
        return False
    return stats.chunk_count > 0 or stats.message_count == 0


def is_indexed(path: str | os.PathLike[str]) -> bool:
    """True if the file has a summary with chunk indexes for all its chunks (a finished file)."""
    with _File(path) as file:
        return _indexed(file.summary())


def _schema_names(
    schemas: dict[int, Schema], channels: dict[int, Channel]
) -> dict[int, str | None]:
    names: dict[int, str | None] = {}
    for channel_id, channel in channels.items():
        schema = schemas.get(channel.schema_id)
        names[channel_id] = schema.name if schema is not None else None
    return names


def iter_messages(
    path: str | os.PathLike[str],
    *,
    keys: Sequence[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
) -> Iterator[RecordedMessage]:
    """Messages in log-time order (ties in file order), log time in ``[start_ns, end_ns)``.

    An indexed file is read through its chunk indexes (only chunks that may match are read).
    An unfinished one (no summary, e.g. the writer was killed) is read linearly up to its last
    complete record and sorted in memory. Raises :class:`RecordingError` at once if the file
    cannot be opened or is not MCAP, and while iterating if a chunk is corrupt.
    """
    file = _File(path)
    try:
        summary = file.summary()
    except BaseException:
        file.close()
        raise
    wanted = None if keys is None else frozenset(keys)
    window = _Window(start_ns, end_ns)
    if _indexed(summary):
        assert summary is not None
        return _iter_indexed(file, summary, wanted, window)
    return _iter_linear(file, wanted, window)


class _Window(NamedTuple):
    start_ns: int | None
    end_ns: int | None

    def keep(self, log_time_ns: int) -> bool:
        return (self.start_ns is None or log_time_ns >= self.start_ns) and (
            self.end_ns is None or log_time_ns < self.end_ns
        )

    def overlaps(self, first_ns: int, last_ns: int) -> bool:
        return (self.start_ns is None or last_ns >= self.start_ns) and (
            self.end_ns is None or first_ns < self.end_ns
        )


def _iter_indexed(
    file: _File, summary: Summary, wanted: frozenset[str] | None, window: _Window
) -> Iterator[RecordedMessage]:
    with file:
        channels = summary.channels
        names = _schema_names(summary.schemas, channels)
        ids = {cid for cid, ch in channels.items() if wanted is None or ch.topic in wanted}
        chunks = sorted(
            (
                index
                for index in summary.chunk_indexes
                if window.overlaps(index.message_start_time, index.message_end_time)
                and (
                    not index.message_index_offsets
                    or not ids.isdisjoint(index.message_index_offsets)
                )
            ),
            key=lambda index: (index.message_start_time, index.chunk_start_offset),
        )
        for cluster in _overlapping_groups(chunks):
            # heapq.merge is stable in the order of its inputs: file order breaks ties.
            cluster.sort(key=lambda index: index.chunk_start_offset)
            lists = [_read_indexed_chunk(file, index, ids, window) for index in cluster]
            merged = lists[0] if len(lists) == 1 else heapq.merge(*lists, key=_by_log_time)
            for raw in merged:
                channel_id = raw.channel_id
                yield RecordedMessage(
                    channels[channel_id].topic,
                    names[channel_id],
                    raw.payload,
                    raw.log_time_ns,
                    raw.publish_time_ns,
                )


def _overlapping_groups(chunks: list[ChunkIndex]) -> Iterator[list[ChunkIndex]]:
    """Runs of chunks (sorted by start) whose time ranges overlap: only those need merging."""
    group: list[ChunkIndex] = []
    group_end = 0
    for index in chunks:
        if group and index.message_start_time > group_end:
            yield group
            group = []
        if not group:
            group_end = index.message_end_time
        group.append(index)
        group_end = max(group_end, index.message_end_time)
    if group:
        yield group


def _read_indexed_chunk(
    file: _File, index: ChunkIndex, ids: set[int], window: _Window
) -> list[_RawMessage]:
    record = file.read_at(index.chunk_start_offset, index.chunk_length)
    opcode, length = _RECORD_HEAD.unpack_from(record)
    if opcode != Opcode.CHUNK or length != len(record) - _RECORD_HEAD.size:
        raise RecordingError(
            f"{file.path}: chunk index at byte {index.chunk_start_offset} is wrong"
        )
    try:
        messages, _ = _split_chunk(_chunk_content(_parse(Chunk, record[_RECORD_HEAD.size :])))
    except _CorruptRecord as err:
        raise RecordingError(
            f"{file.path}: corrupt chunk at byte {index.chunk_start_offset}: {err}"
        ) from None
    kept = [raw for raw in messages if raw.channel_id in ids and window.keep(raw.log_time_ns)]
    kept.sort(key=_by_log_time)  # stable, and linear when already in order
    return kept


def _iter_linear(
    file: _File, wanted: frozenset[str] | None, window: _Window
) -> Iterator[RecordedMessage]:
    with file:
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        out: list[tuple[int, int, RecordedMessage]] = []
        for item in _linear_items(_Scanner(file.stream, file.size), tolerant=False):
            if isinstance(item, Schema):
                schemas.setdefault(item.id, item)
            elif isinstance(item, Channel):
                channels.setdefault(item.id, item)
            elif isinstance(item, _Batch):
                for raw in item.messages:
                    channel = channels.get(raw.channel_id)
                    if channel is None:
                        raise RecordingError(
                            f"{file.path}: message on undefined channel {raw.channel_id}"
                        )
                    if (wanted is None or channel.topic in wanted) and window.keep(raw.log_time_ns):
                        schema = schemas.get(channel.schema_id)
                        message = RecordedMessage(
                            channel.topic,
                            None if schema is None else schema.name,
                            raw.payload,
                            raw.log_time_ns,
                            raw.publish_time_ns,
                        )
                        out.append((raw.log_time_ns, len(out), message))
        out.sort(key=_by_log_time)
        for _, _, message in out:
            yield message


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """Metadata records by name (a later record of the same name wins)."""
    with _File(path) as file:
        summary = file.summary()
        result: dict[str, dict[str, str]] = {}
        if _indexed(summary):
            assert summary is not None
            for index in summary.metadata_indexes:
                record = file.read_at(index.offset, index.length)
                if record[0] != Opcode.METADATA:
                    raise RecordingError(f"{file.path}: metadata index at {index.offset} is wrong")
                try:
                    metadata = _parse(Metadata, record[_RECORD_HEAD.size :])
                except _CorruptRecord as err:
                    raise RecordingError(f"{file.path}: corrupt metadata: {err}") from None
                result[metadata.name] = dict(metadata.metadata)
            return result
        for item in _linear_items(_Scanner(file.stream, file.size), tolerant=False):
            if isinstance(item, Metadata):
                result[item.name] = dict(item.metadata)
        return result


def read_channels(path: str | os.PathLike[str]) -> list[ChannelSpec]:
    """Every channel of the file with its schema, in channel-id order."""
    with _File(path) as file:
        summary = file.summary()
        if _indexed(summary):
            assert summary is not None
            schemas, channels = summary.schemas, summary.channels
        else:
            schemas, channels = {}, {}
            for item in _linear_items(_Scanner(file.stream, file.size), tolerant=False):
                if isinstance(item, Schema):
                    schemas.setdefault(item.id, item)
                elif isinstance(item, Channel):
                    channels.setdefault(item.id, item)
    specs = []
    for channel_id in sorted(channels):
        channel = channels[channel_id]
        schema = schemas.get(channel.schema_id)
        specs.append(
            ChannelSpec(
                topic=channel.topic,
                message_encoding=channel.message_encoding,
                schema_name="" if schema is None else schema.name,
                schema_encoding="" if schema is None else schema.encoding,
                schema_data=b"" if schema is None else bytes(schema.data),
            )
        )
    return specs


# --------------------------------------------------------------------------------------------
# recovery

# Records that only index or summarise the data: cutting one of them loses nothing.
_DERIVED = frozenset(
    {
        Opcode.HEADER,
        Opcode.MESSAGE_INDEX,
        Opcode.CHUNK_INDEX,
        Opcode.ATTACHMENT_INDEX,
        Opcode.METADATA_INDEX,
        Opcode.STATISTICS,
        Opcode.SUMMARY_OFFSET,
        Opcode.DATA_END,
        Opcode.FOOTER,
    }
)
RECOVERY_METADATA = "pushwatch.recovery"


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> RecoverReport:
    """Rewrite a possibly truncated or damaged recording as a new, fully indexed file.

    Keeps every complete, valid chunk and every message, schema, channel, metadata and
    attachment record outside chunks; drops a partial last record and corrupt chunks (the report
    counts them). ``dst`` appears only when complete (written beside it, then renamed), with
    one more metadata record, ``pushwatch.recovery``, saying what was done.
    """
    src_path, dst_path = Path(src), Path(dst)
    with _File(src_path) as file:
        if dst_path.exists() and os.path.samefile(src_path, dst_path):
            raise RecordingError(f"{dst_path}: the destination is the source")
        partial = dst_path.with_name(f".{dst_path.name}.{os.getpid()}.partial")
        try:
            with open(partial, "wb") as out:
                report = _rewrite(file, out, str(dst_path))
                out.flush()
                os.fsync(out.fileno())
            os.replace(partial, dst_path)
        except OSError as err:
            partial.unlink(missing_ok=True)
            raise RecordingError(f"{dst_path}: cannot write: {err.strerror or err}") from None
        except BaseException:
            partial.unlink(missing_ok=True)
            raise
    return report


class _Rewrite:
    """State of one recovery: id maps from the source to the new file, and the tally."""

    def __init__(self, writer: _ChunkedWriter) -> None:
        self.writer = writer
        self.schema_ids: dict[int, int] = {0: 0}
        self.slots: dict[int, _Slot] = {}
        self.messages = 0
        self.chunks = 0
        self.chunks_dropped = 0
        self.messages_dropped = 0
        self.bytes_dropped = 0
        self.problems: list[str] = []

    def take(self, item: _Item) -> None:
        if isinstance(item, _Batch):
            self._take_messages(item)
        elif isinstance(item, Schema):
            if item.id not in self.schema_ids:
                self.schema_ids[item.id] = self.writer.add_schema(
                    item.name, item.encoding, item.data
                )
        elif isinstance(item, Channel):
            self._take_channel(item)
        elif isinstance(item, Metadata):
            self.writer.add_metadata(item.name, dict(item.metadata))
        elif isinstance(item, Attachment):
            self.writer.add_attachment(item)
        else:
            self.bytes_dropped += item.size
            self.chunks_dropped += item.opcode == Opcode.CHUNK
            what = _opcode_name(item.opcode)
            self.problems.append(f"dropped a corrupt {what} at byte {item.offset}: {item.reason}")

    def _take_channel(self, channel: Channel) -> None:
        if channel.id in self.slots:
            return
        schema_id = self.schema_ids.get(channel.schema_id)
        if schema_id is None:
            self.problems.append(f"channel {channel.topic!r} lost its schema; kept schemaless")
            schema_id = 0
        self.slots[channel.id] = self.writer.add_channel(
            channel.topic, channel.message_encoding, schema_id, dict(channel.metadata)
        )

    def _take_messages(self, batch: _Batch) -> None:
        self.chunks += batch.from_chunk
        append, slots = self.writer.append, self.slots
        orphans = 0
        for raw in batch.messages:
            slot = slots.get(raw.channel_id)
            if slot is None:
                orphans += 1
                continue
            append(slot, raw.payload, raw.log_time_ns, raw.publish_time_ns)
        self.messages += len(batch.messages) - orphans
        if orphans:
            self.messages_dropped += orphans
            self.problems.append(f"dropped {orphans} messages of undefined channels")

    def take_stop(self, stop: _Stop, size: int) -> None:
        if stop.reason != "truncated":
            return
        cut = size - stop.offset
        if stop.opcode is not None and stop.opcode in _DERIVED:
            self.problems.append(f"file ends inside a {_opcode_name(stop.opcode)} (nothing lost)")
            return
        self.bytes_dropped += cut
        self.chunks_dropped += stop.opcode == Opcode.CHUNK
        self.problems.append(
            f"dropped a partial {_opcode_name(stop.opcode)} at byte {stop.offset} ({cut} bytes)"
        )


def _rewrite(file: _File, out: IO[bytes], destination: str) -> RecoverReport:
    writer = _ChunkedWriter(
        out,
        chunk_size=DEFAULT_CHUNK_SIZE,
        max_chunk_duration_ns=DEFAULT_MAX_CHUNK_DURATION_NS,
    )
    state = _Rewrite(writer)
    scanner = _Scanner(file.stream, file.size)
    for item in _linear_items(scanner, tolerant=True):
        state.take(item)
    assert scanner.stop is not None
    state.take_stop(scanner.stop, file.size)
    report = RecoverReport(
        source=file.path,
        destination=destination,
        finished=scanner.stop.reason in ("data_end", "footer"),
        messages=state.messages,
        chunks=state.chunks,
        chunks_dropped=state.chunks_dropped,
        messages_dropped=state.messages_dropped,
        bytes_dropped=state.bytes_dropped,
        problems=state.problems,
    )
    writer.add_metadata(
        RECOVERY_METADATA,
        {
            "source": os.path.basename(file.path),
            "source_finished": str(report.finished).lower(),
            "messages": str(report.messages),
            "chunks_dropped": str(report.chunks_dropped),
            "bytes_dropped": str(report.bytes_dropped),
            "data_lost": str(report.data_lost).lower(),
        },
    )
    writer.finish()
    return report
