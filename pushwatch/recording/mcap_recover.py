"""Recovery: a possibly truncated or damaged recording rewritten as a new, fully indexed file.

For a file whose writer was SIGKILLed (or that was cut or garbled): it walks the file with
:mod:`~pushwatch.recording.mcap_scan`, writes what is usable with the low-level writer and says
in a :class:`RecoverReport` what was kept and what was dropped.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import IO

import msgspec
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Metadata, Schema

from pushwatch.recording.mcap_chunked import _ChunkedWriter, _Slot
from pushwatch.recording.mcap_file import _File
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_scan import (
    _Batch,
    _Item,
    _linear_items,
    _opcode_name,
    _Scanner,
    _Stop,
)
from pushwatch.recording.mcap_writer import DEFAULT_CHUNK_SIZE, DEFAULT_MAX_CHUNK_DURATION_NS

__all__ = ["RecoverReport", "recover"]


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
