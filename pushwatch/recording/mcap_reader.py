"""Reading a recording: messages in log-time order, its metadata, its channels, is it indexed.

An indexed file is read through its chunk indexes (only chunks that may match are read); an
unfinished one (no summary, e.g. the writer was killed) linearly, with
:mod:`~pushwatch.recording.mcap_scan`.
"""

from __future__ import annotations

import heapq
import os
from collections.abc import Iterator, Sequence
from operator import itemgetter
from typing import NamedTuple

import msgspec
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, Metadata, Schema
from mcap.summary import Summary

from pushwatch.recording.mcap_file import _File
from pushwatch.recording.mcap_format import _RECORD_HEAD, RecordingError
from pushwatch.recording.mcap_records import (
    _chunk_content,
    _CorruptRecord,
    _parse,
    _RawMessage,
    _split_chunk,
)
from pushwatch.recording.mcap_scan import _Batch, _linear_items, _Scanner

__all__ = [
    "ChannelSpec",
    "RecordedMessage",
    "is_indexed",
    "iter_messages",
    "read_channels",
    "read_metadata",
]

_by_log_time = itemgetter(0)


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
