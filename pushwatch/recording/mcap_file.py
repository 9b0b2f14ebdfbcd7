"""An open recording (package-private): magic checked, size known, summary read on demand.

The summary is believed only if the footer, its CRC and the chunk indexes hold; otherwise the
file counts as unfinished and is read linearly.
"""

from __future__ import annotations

import os
import struct
import zlib
from typing import IO

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.summary import Summary

from pushwatch.recording.mcap_format import _MAGIC, _RECORD_HEAD, RecordingError

_FOOTER_SIZE = _RECORD_HEAD.size + 8 + 8 + 4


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
