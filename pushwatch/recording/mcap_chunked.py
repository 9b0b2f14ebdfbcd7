"""The low-level MCAP writer (package-private): ids in, bytes out, for RecordingWriter and recover.

It writes chunked, zstd-compressed MCAP with message indexes, chunk indexes, statistics and a
summary, so Foxglove and the ``mcap`` CLI open it directly.

Why the message path does not go through ``mcap.writer.Writer``: the library builds a dataclass
and a dozen ``struct.pack`` calls per message and writes every message-index entry in Python.
That caps it below what a recorder of the whole bus needs. Here a message is one ``struct.pack``
plus two buffer appends, and message indexes are written straight from ``array('Q')`` memory.
Every other record (header, schemas, channels, chunks, metadata, indexes, statistics, footer) is
serialised by the library's own record classes, and all parsing uses them too.

Crash safety: schema, channel and metadata records are written outside chunks and flushed as
soon as they are known; each chunk is flushed to the OS the moment it is complete. A chunk closes
when it reaches ``chunk_size`` bytes or when it holds ``max_chunk_duration_ns`` of log time,
whichever comes first, or when its writer's idle timer finds it still open (``open_chunk``,
``close_chunk_if_open``: on the wall clock, whatever the log time is), so after SIGKILL of the
writer at most about one second of messages (the open chunk, still in memory) is missing.
:func:`~pushwatch.recording.mcap_recover.recover` rebuilds a fully indexed file from what is on
disk. Neither SIGKILL nor a crash of Python loses
data that the OS already has; surviving a power cut as well would need an fsync per chunk, which
this module does not do.

A write the stream refuses (a full disk, EIO, ...) leaves the writer *broken*: the file holds
the records before the failing one and perhaps part of it, which is what ``recover`` reads. From
then on every call raises :class:`WriterBroken` (nothing more is compressed or written, and no
summary is written over a data section with a hole in it).
"""

from __future__ import annotations

import io
import struct
import sys
import zlib
from array import array
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version
from typing import IO, Any

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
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
from mcap.writer import LIBRARY_IDENTIFIER

from pushwatch.recording.mcap_format import _MAGIC, _MESSAGE_FIELDS_SIZE, _RECORD_HEAD

# zstd level 1: on our JSON it compresses as well as level 3 at twice the speed.
_ZSTD_LEVEL = 1
# opcode, record length, channel id, sequence, log time, publish time: one message record's head
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
# The opcode as a plain int: packing the IntEnum member costs ~0.3 µs a message (its lookup and
# its conversion), more than the rest of the struct.pack.
_MESSAGE_OPCODE = int(Opcode.MESSAGE)
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, length, channel id, entries length
_UNARMED = -1  # chunk deadline before the chunk's first message has set it
_MAX_ID = 0xFFFF  # schema and channel ids are uint16 in MCAP
_BIG_ENDIAN = sys.byteorder == "big"


class WriterBroken(RuntimeError):
    """An earlier write to the stream failed; the writer takes nothing more. ``cause`` is why."""

    def __init__(self, cause: BaseException) -> None:
        super().__init__(f"an earlier write failed: {cause}")
        self.cause = cause


def _library_name() -> str:
    try:
        ours = version("pushwatch")
    except PackageNotFoundError:
        ours = "0.0.0"
    return f"pushwatch/{ours}; {LIBRARY_IDENTIFIER}"


class _Slot:
    """Per-channel state of the writer: its id and the open chunk's index (time, offset, ...)."""

    __slots__ = ("channel_id", "index")

    def __init__(self, channel_id: int) -> None:
        self.channel_id = channel_id
        self.index = array("Q")


def _record_bytes(record: Any) -> bytes:
    return _records_bytes([record])


def _records_bytes(records: Sequence[Any]) -> bytes:
    """The records, encoded one after the other (as a file holds them)."""
    builder = RecordBuilder()
    for record in records:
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
        # The summary's chunk indexes, encoded as each chunk closes: the file needs one per
        # chunk for its whole life (two a second when recording a run), and as ChunkIndex
        # objects, each with a dict of per-channel offsets, they held ~1.3 KB a chunk (+0.17
        # MB/min of Python heap in a realtime run, benchmarks/bench_soak.py); encoded, ~0.3 KB.
        self._chunk_index_records = bytearray()
        self._chunk_count = 0
        self._metadata_indexes: list[MetadataIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._start_ns = 0
        self._end_ns = 0
        self._finished = False
        self._broken: BaseException | None = None  # the write that failed, see WriterBroken
        self._write(_MAGIC + _record_bytes(Header(profile="", library=_library_name())))
        self._flush()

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
        self._check_open()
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
        self._chunk_index_records += _record_bytes(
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
        self._chunk_count += 1
        first_chunk = self._chunk_count == 1
        self._start_ns = start_ns if first_chunk else min(self._start_ns, start_ns)
        self._end_ns = max(self._end_ns, end_ns)
        self._buf = bytearray()
        self._write(chunk_bytes)
        self._write_now(index_bytes)

    def flush(self) -> None:
        """Close the open chunk (if any) and flush: everything so far survives a crash."""
        self._check_open()
        self.close_chunk()
        self._flush()

    @property
    def open_chunk(self) -> int | None:
        """The number of the chunk being filled (another for every chunk), or None when no
        message waits: what an idle timer compares between two looks."""
        return self._chunk_count if self._buf else None

    def close_chunk_if_open(self, chunk: int) -> bool:
        """Close the open chunk if it is still ``chunk`` (an earlier :attr:`open_chunk`)."""
        if self._buf and chunk == self._chunk_count:
            self.flush()
            return True
        return False

    def finish(self) -> None:
        """Close the open chunk and write the data end, the summary and the footer.

        Raises :class:`WriterBroken` after a failed write: the file stays unfinished."""
        if self._finished:
            return
        self._check_open()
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
        self._flush()
        self._finished = True

    def _summary(self, summary_start: int) -> tuple[bytes, int]:
        statistics = Statistics(
            attachment_count=len(self._attachment_indexes),
            channel_count=len(self._channels),
            channel_message_counts=dict(self._channel_counts),
            chunk_count=self._chunk_count,
            message_count=self._message_count,
            metadata_count=len(self._metadata_indexes),
            message_start_time=self._start_ns,
            message_end_time=self._end_ns,
            schema_count=len(self._schemas),
        )
        groups: list[tuple[Opcode, bytes]] = [
            (Opcode.SCHEMA, _records_bytes(self._schemas)),
            (Opcode.CHANNEL, _records_bytes(self._channels)),
            (Opcode.STATISTICS, _record_bytes(statistics)),
            (Opcode.CHUNK_INDEX, bytes(self._chunk_index_records)),
            (Opcode.ATTACHMENT_INDEX, _records_bytes(self._attachment_indexes)),
            (Opcode.METADATA_INDEX, _records_bytes(self._metadata_indexes)),
        ]
        parts: list[bytes] = []
        offsets: list[SummaryOffset] = []
        length = 0
        for opcode, group in groups:
            if not group:  # no offset for an empty group (the spec: offsets point at groups)
                continue
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + length,
                    group_length=len(group),
                )
            )
            parts.append(group)
            length += len(group)
        summary_offset_start = summary_start + length
        parts.append(_records_bytes(offsets))
        return b"".join(parts), summary_offset_start

    @property
    def message_count(self) -> int:
        return self._message_count + sum(len(slot.index) // 2 for slot in self._slots)

    @property
    def bytes_written(self) -> int:
        return self._pos

    @property
    def broken(self) -> BaseException | None:
        """The error of the write that failed, or None."""
        return self._broken

    def _check_open(self) -> None:
        if self._broken is not None:
            raise WriterBroken(self._broken)
        if self._finished:
            raise RuntimeError("the recording is finished")

    def _write_now(self, data: bytes) -> None:
        self._write(data)
        self._flush()

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        try:
            while view:
                # A raw (unbuffered) stream may take only part of it (None: nothing, try again).
                written = self._out.write(view)
                view = view[written or 0 :]
        except Exception as err:  # OSError (ENOSPC, EIO, ...) or a closed stream's ValueError
            self._broken = err
            raise
        self._pos += len(data)

    def _flush(self) -> None:
        try:
            self._out.flush()
        except Exception as err:
            self._broken = err
            raise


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
