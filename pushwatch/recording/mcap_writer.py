"""Writing the bus to MCAP: :class:`RecordingWriter`, one channel per key, one schema per type.

Writing produces chunked, zstd-compressed MCAP with message indexes, chunk indexes, statistics
and a summary, so Foxglove and the ``mcap`` CLI open it directly. The bytes are laid out by
:mod:`~pushwatch.recording.mcap_chunked`, which also says what a crash of the writer costs.
"""

from __future__ import annotations

import contextlib
from types import TracebackType
from typing import IO

from bus_schemas import codec
from pushwatch.recording.mcap_chunked import WriterBroken, _ChunkedWriter, _Slot

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_MAX_CHUNK_DURATION_NS",
    "MESSAGE_ENCODING",
    "SCHEMA_ENCODING",
    "RecordingWriter",
    "WriterBroken",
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


class RecordingWriter:
    """Writes bus messages to MCAP: one channel per key, one JSON Schema per message type.

    Not thread-safe: the recorder must call it from one thread (or under one lock). The stream
    is not closed by :meth:`finish`. A write the stream refuses (a full disk, ...) raises, and
    from then on every call raises :class:`WriterBroken`: the file stays unfinished, readable up
    to its last complete chunk, and ``recover`` rebuilds it. Call :meth:`close_chunk_if_older`
    from an idle timer if the bus can go quiet, so an open chunk does not wait for the next
    message to be written.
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
        self._schema_ids: dict[str, int] = {}  # by schema name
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
        schema = codec.key_schema(key)
        schema_id = 0
        if schema is not None:
            name, data = schema
            schema_id = self._schema_ids.get(name, 0)
            if schema_id == 0:
                schema_id = self._writer.add_schema(name, SCHEMA_ENCODING, data)
                self._schema_ids[name] = schema_id
        slot = self._writer.add_channel(key, MESSAGE_ENCODING, schema_id, {})
        self._slots[key] = slot
        return slot

    # --- derived channels (analysis, pushwatch/viz/scene.py): a schema of their own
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
    def broken(self) -> BaseException | None:
        """Why the writer takes nothing more (the write that failed), or None."""
        return self._writer.broken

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
