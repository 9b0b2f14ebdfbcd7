"""The MCAP framing that the writer, the reader and recovery share, and the reader's error.

Only what more than one of them needs is here: the magic, the record head, the fixed fields of a
message record and the largest record body believed. Each module keeps the rest of what it knows
of the format beside the code that uses it.
"""

from __future__ import annotations

import struct

__all__ = ["RecordingError"]

_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, record length
_MESSAGE_FIELDS = struct.Struct("<HIQQ")
_MESSAGE_FIELDS_SIZE = _MESSAGE_FIELDS.size  # 22
# Record bodies longer than this are not believed (garbage lengths must not allocate gigabytes).
_MAX_RECORD_BYTES = 1 << 31


class RecordingError(Exception):
    """A recording that cannot be read: missing, not MCAP, or corrupt. The message is one line."""
