"""``pushwatch info`` and ``pushwatch recover``: exit codes and output, nothing else.

Exit codes follow the ``mcap`` CLI: 0 fine, 2 unreadable input (one line on stderr, never a
traceback), and for recover 3 when data was lost (a partial or corrupt chunk was dropped).
"""

from __future__ import annotations

import sys
from pathlib import Path

from pushwatch.recording.inspect import recording_report, render_table, report_json
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_recover import RecoverReport, recover

EXIT_OK = 0
EXIT_UNREADABLE = 2
EXIT_DATA_LOST = 3


def _fail(err: RecordingError) -> int:
    # One line even if a message ever spans several: scripts grep stderr.
    print(f"pushwatch: error: {' '.join(str(err).split())}", file=sys.stderr)
    return EXIT_UNREADABLE


def info_command(path: str, *, as_json: bool) -> int:
    """Print the per-channel report of a recording as a table, or as JSON on stdout."""
    try:
        report = recording_report(path)
    except RecordingError as err:
        return _fail(err)
    if as_json:
        sys.stdout.write(report_json(report) + "\n")
    else:
        render_table(report)
    if not report.indexed:
        print(
            f"pushwatch: warning: {path} is not indexed (its writer did not finish); it was read "
            "up to its last complete chunk. `pushwatch recover` rebuilds it.",
            file=sys.stderr,
        )
    return EXIT_OK


def default_destination(src: str) -> Path:
    path = Path(src)
    return path.with_name(f"{path.stem}.recovered.mcap")


def recover_command(src: str, dst: str | None) -> int:
    """Rewrite ``src`` as a fully indexed file (default ``<src stem>.recovered.mcap``)."""
    destination = Path(dst) if dst is not None else default_destination(src)
    try:
        report = recover(src, destination)
    except RecordingError as err:
        return _fail(err)
    print(_describe(report))
    return EXIT_DATA_LOST if report.data_lost else EXIT_OK


def _describe(report: RecoverReport) -> str:
    lines = [
        f"recovered {report.messages} messages ({report.chunks} chunks) from {report.source} "
        f"into {report.destination}"
    ]
    lines += [f"  - {problem}" for problem in report.problems]
    if not report.finished:
        lines.append(
            "  - the source was never finished (its writer died): messages it had not yet "
            "flushed, at most its last open chunk, are not in the file"
        )
    if report.data_lost:
        lines.append(f"data lost: {report.chunks_dropped} chunk(s), {report.bytes_dropped} bytes")
    return "\n".join(lines)
