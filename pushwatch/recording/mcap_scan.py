"""Walking a possibly truncated file record by record, without its summary (package-private).

What a reader of an unfinished file and recovery both use: the top-level records in file order
up to the data end, the end of the file or a partial last record, and why the walk stopped.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import IO, Any, Literal, NamedTuple

from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Metadata, Schema

from pushwatch.recording.mcap_format import _MAGIC, _MAX_RECORD_BYTES, _RECORD_HEAD, RecordingError
from pushwatch.recording.mcap_records import (
    _chunk_content,
    _CorruptRecord,
    _parse,
    _RawMessage,
    _split_chunk,
)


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
