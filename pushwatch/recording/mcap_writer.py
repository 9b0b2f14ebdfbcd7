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
from bus_schemas.keys import run_id_in_topic, topic_of
from pushwatch.recording.mcap_chunked import WriterBroken, _ChunkedWriter, _Slot

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_MAX_CHUNK_DURATION_NS",
    "MESSAGE_ENCODING",
    "SCHEMA_ENCODING",
    "TOPICS_METADATA",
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
# The metadata record that says how topics name bus keys: ``{"form": "run-relative", "run_id":
# ...}``, written when the first bus key is. Files without it name every channel by its key.
TOPICS_METADATA = "pushwatch.topics"
TOPIC_FORM = "run-relative"


class RecordingWriter:
    """Writes bus messages to MCAP: one channel per key, one JSON Schema per message type.

    A channel's topic is its key relative to the run's prefix (``/sim/clock`` for
    ``pushwatch/<run-id>/sim/clock``, :func:`bus_schemas.keys.topic_of`), so that one Foxglove
    layout fits every recording; the run id goes into the ``pushwatch.topics`` metadata record
    once, with the first key. A file holds one run: a key of another run is refused
    (ValueError), since its topics would be the first run's.

    Not thread-safe: the recorder must call it from one thread (or under one lock). The stream
    is not closed by :meth:`finish`. A write the stream refuses (a full disk, ...) raises, and
    from then on every call raises :class:`WriterBroken`: the file stays unfinished, readable up
    to its last complete chunk, and ``recover`` rebuilds it. Call :meth:`close_chunk_if_open`
    from an idle timer, so that an open chunk does not wait for the next message (a quiet bus)
    or for log time to move on (log time that is not the wall clock's).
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
        self._slots: dict[str, _Slot] = {}  # by the name written (a key, or a derived topic)
        self._by_topic: dict[str, _Slot] = {}
        self._run_id: str | None = None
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
        topic = topic_of(key)
        run_id = run_id_in_topic(key)
        if run_id is not None:
            self._check_run(run_id, key)
        slot = self._by_topic.get(topic)
        if slot is None:
            slot = self._by_topic[topic] = self._add_bus_channel(topic)
        self._slots[key] = slot
        return slot

    def _check_run(self, run_id: str, key: str) -> None:
        if self._run_id is None:
            self._run_id = run_id
            self._writer.add_metadata(TOPICS_METADATA, {"form": TOPIC_FORM, "run_id": run_id})
        elif run_id != self._run_id:
            raise ValueError(
                f"{key!r} is not of run {self._run_id!r}: a recording holds one run "
                "(its topics are relative to the run's prefix)"
            )

    def _add_bus_channel(self, topic: str) -> _Slot:
        kind = codec.type_for_topic(topic)
        schema_id = 0
        if kind is not None:
            name = codec.schema_name(kind)
            schema_id = self._schema_ids.get(name, 0)
            if schema_id == 0:
                data = codec.json_schema_bytes(kind)
                schema_id = self._writer.add_schema(name, SCHEMA_ENCODING, data)
                self._schema_ids[name] = schema_id
        return self._writer.add_channel(topic, MESSAGE_ENCODING, schema_id, {})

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
        if topic in self._slots or topic in self._by_topic:
            raise ValueError(f"channel {topic!r} is already open")
        if not schema_name:
            raise ValueError("a derived channel needs a schema name")
        key = (schema_name, schema_encoding, bytes(schema_data))
        schema_id = self._explicit_schema_ids.get(key)
        if schema_id is None:
            schema_id = self._explicit_schema_ids[key] = self._writer.add_schema(*key)
        slot = self._writer.add_channel(topic, message_encoding, schema_id, {})
        self._slots[topic] = self._by_topic[topic] = slot

    def has_channel(self, topic: str) -> bool:
        return topic in self._slots or topic in self._by_topic

    @property
    def run_id(self) -> str | None:
        """The run whose keys this file holds (None until the first key is written)."""
        return self._run_id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def flush(self) -> None:
        """Write out the open chunk now (e.g. before a planned risky step)."""
        self._writer.flush()

    @property
    def open_chunk(self) -> int | None:
        """Which chunk is being filled (a number that changes with every chunk), or None."""
        return self._writer.open_chunk

    def close_chunk_if_open(self, chunk: int | None) -> bool:
        """Write out the open chunk if it is still ``chunk``, what :attr:`open_chunk` said at an
        earlier look: an idle timer that looks every T closes a chunk T–2T old on its own clock
        (the recorder's is the wall clock; log time may run far faster, see the recorder)."""
        return chunk is not None and self._writer.close_chunk_if_open(chunk)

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
