"""Recording the bus to MCAP, reading it back, inspecting and recovering it.

- :mod:`~pushwatch.recording.mcap_io`: the only module that imports ``mcap`` (writer, reader,
  recovery of files whose writer was killed).
- :mod:`~pushwatch.recording.seqcheck`: loss, duplicates, reordering from header ``seq``.
- :mod:`~pushwatch.recording.inspect`: the per-channel report, as a table or JSON.
- :mod:`~pushwatch.recording.commands`: ``info`` and ``recover`` CLI entry points.
"""

from pushwatch.recording.commands import info_command, recover_command
from pushwatch.recording.inspect import ChannelInfo, RecordingReport, channel_report
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_io import RecoverReport, recover
from pushwatch.recording.mcap_reader import (
    RecordedMessage,
    is_indexed,
    iter_messages,
    read_metadata,
)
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
