"""Recording the bus to MCAP, reading it back, inspecting and recovering it.

- The only modules that import ``mcap``, one job each:
  :mod:`~pushwatch.recording.mcap_writer` (``RecordingWriter``) on
  :mod:`~pushwatch.recording.mcap_chunked` (the low-level chunked writer);
  :mod:`~pushwatch.recording.mcap_reader` (``iter_messages``, ``read_metadata``, ...) on
  :mod:`~pushwatch.recording.mcap_file`, :mod:`~pushwatch.recording.mcap_scan` and
  :mod:`~pushwatch.recording.mcap_records`; :mod:`~pushwatch.recording.mcap_recover`
  (recovery of files whose writer was killed); :mod:`~pushwatch.recording.mcap_format`, the
  framing they share and ``RecordingError``.
- :mod:`~pushwatch.recording.seqcheck`: loss, duplicates, reordering from header ``seq``.
- :mod:`~pushwatch.recording.inspect`: the per-channel report, as a table or JSON.
- :mod:`~pushwatch.recording.commands`: ``info`` and ``recover`` CLI entry points.
- :mod:`~pushwatch.recording.destination`: may a recording be written at a path? (checked
  before any process starts).
"""

from pushwatch.recording.commands import info_command, recover_command
from pushwatch.recording.inspect import ChannelInfo, RecordingReport, channel_report
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_reader import (
    RecordedMessage,
    is_indexed,
    iter_messages,
    read_metadata,
)
from pushwatch.recording.mcap_recover import RecoverReport, recover
from pushwatch.recording.mcap_writer import RecordingWriter

__all__ = [
    "ChannelInfo",
    "RecordedMessage",
    "RecordingError",
    "RecordingReport",
    "RecordingWriter",
    "RecoverReport",
    "channel_report",
    "info_command",
    "is_indexed",
    "iter_messages",
    "read_metadata",
    "recover",
    "recover_command",
]
