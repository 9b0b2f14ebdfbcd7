"""MCAP files of the bus, read and recovered (the writer is in its own modules).

Writing is :mod:`~pushwatch.recording.mcap_writer` (bytes laid out by
:mod:`~pushwatch.recording.mcap_chunked`, which says what SIGKILL of the writer costs).
:func:`recover` rebuilds a fully indexed file from what is on disk.
"""

from __future__ import annotations

import heapq
import io
import os
import struct
import zlib
from collections.abc import Iterator, Sequence
from operator import itemgetter
from pathlib import Path
from typing import IO, Any, Literal, NamedTuple

import msgspec
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    ChunkIndex,
    Metadata,
    Schema,
)
from mcap.stream_reader import get_chunk_data_stream
from mcap.summary import Summary

from pushwatch.recording.mcap_chunked import _ChunkedWriter, _Slot
from pushwatch.recording.mcap_format import (
    _MAGIC,
    _MAX_RECORD_BYTES,
    _MESSAGE_FIELDS,
    _MESSAGE_FIELDS_SIZE,
    _RECORD_HEAD,
    RecordingError,
)
from pushwatch.recording.mcap_writer import DEFAULT_CHUNK_SIZE, DEFAULT_MAX_CHUNK_DURATION_NS

__all__ = [
    "ChannelSpec",
    "RecordedMessage",
    "RecoverReport",
    "is_indexed",
    "iter_messages",
    "read_channels",
    "read_metadata",
    "recover",
]

_FOOTER_SIZE = _RECORD_HEAD.size + 8 + 8 + 4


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
