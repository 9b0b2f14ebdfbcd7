"""Where a recording may go: a path checked before any process starts.

`pushwatch run --record FILE` and `pushwatch record FILE` call :func:`check_destination` first,
so a directory, a path under ``/proc``, a parent that cannot be created, a read-only file system
or a directory without write permission is one line and exit 2, not a traceback after the run
has started. The check does what the recorder will do: it creates the parent directories and a
small file beside the destination (then removes it). The directory must take a new file anyway:
that is where ``pushwatch recover`` writes by default. An existing destination is not touched.

Standard library only.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from pathlib import Path

__all__ = ["PROBE_BYTES", "DestinationError", "check_destination"]

# Bytes written by the probe: a file system with no room even for this is refused at once.
PROBE_BYTES = 4096


class DestinationError(ValueError):
    """A path no recording can be written to; the message is one line naming it."""


def check_destination(path: str | os.PathLike[str]) -> Path:
    """``path`` as a Path if a recording can be written there, else :class:`DestinationError`."""
    text = os.fspath(path)
    if not text:
        raise DestinationError("the recording's path is empty")
    if text.endswith(("/", os.sep)):
        raise DestinationError(f"{text}: names a directory; give the recording a file name")
    target = Path(text)
    if target.is_dir():
        raise DestinationError(f"{text}: is a directory, not a file")
    if target.exists() and not target.is_file():
        raise DestinationError(f"{text}: exists and is not a regular file")
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        blocker = next((p for p in (parent, *parent.parents) if p.is_file()), None)
        if blocker is not None:
            raise DestinationError(f"{text}: {blocker} is a file, not a directory") from None
        why = _why(err)
        raise DestinationError(f"{text}: cannot create the directory {parent}: {why}") from None
    _probe(text, parent)
    if target.exists():
        try:
            with open(target, "r+b"):  # may we write it? (opened without truncating)
                pass
        except OSError as err:
            raise DestinationError(f"{text}: cannot write it: {_why(err)}") from None
    return target


def _probe(text: str, parent: Path) -> None:
    """Create, fill and remove a small file in ``parent``: may a recording be written here?"""
    try:
        fd, probe = tempfile.mkstemp(prefix=".pushwatch-probe-", dir=parent)
    except OSError as err:
        if err.errno == errno.ENOENT and parent.is_dir():  # /proc, /sys: no new files there
            why = "this file system does not take new files"
        else:
            why = _why(err)
        raise DestinationError(f"{text}: cannot create a file in {parent}: {why}") from None
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(bytes(PROBE_BYTES))
            stream.flush()
    except OSError as err:
        raise DestinationError(f"{text}: cannot write in {parent}: {_why(err)}") from None
    finally:
        with contextlib.suppress(OSError):
            os.unlink(probe)


def _why(err: OSError) -> str:
    return err.strerror or str(err)
