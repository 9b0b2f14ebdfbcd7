"""Parsing MCAP records strictly: one record body, one chunk checked and split into messages.

A record whose framing is intact but whose content is not raises ``_CorruptRecord``: the reader
turns it into :class:`~pushwatch.recording.mcap_format.RecordingError`, recovery drops the record
and goes on. Package-private.
"""

from __future__ import annotations

import io
import struct
import zlib
from typing import Any, NamedTuple

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Schema
from mcap.stream_reader import get_chunk_data_stream

from pushwatch.recording.mcap_format import (
    _MAX_RECORD_BYTES,
    _MESSAGE_FIELDS,
    _MESSAGE_FIELDS_SIZE,
    _RECORD_HEAD,
)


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
