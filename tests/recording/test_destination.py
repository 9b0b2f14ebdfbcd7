"""check_destination: every path no recorder could write is one DestinationError, at once."""

from __future__ import annotations

import os
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from pushwatch.recording.destination import DestinationError, check_destination

REPO = Path(__file__).resolve().parents[2]
NOBODY = 65534


def no_probe_left(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.startswith(".pushwatch-probe-")]


def test_a_new_file_in_a_new_directory_is_fine_and_nothing_is_left(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "run.mcap"
    assert check_destination(str(target)) == target
    assert target.parent.is_dir() and not target.exists()  # the recorder creates it, not us
    assert no_probe_left(target.parent)


def test_an_existing_file_is_fine_and_untouched(tmp_path: Path) -> None:
    target = tmp_path / "old.mcap"
    target.write_bytes(b"old contents")
    before = target.stat()
    check_destination(target)
    assert target.read_bytes() == b"old contents" and target.stat().st_mtime == before.st_mtime
    assert no_probe_left(tmp_path)


@pytest.mark.parametrize(
    ("path", "why"),
    [
        ("{tmp}", "is a directory"),
        ("{tmp}/", "names a directory"),
        ("{tmp}/file/x.mcap", "is a file, not a directory"),
        ("/proc/x.mcap", "does not take new files"),
        ("/proc/no-such-dir/x.mcap", "cannot create the directory /proc/no-such-dir"),
        ("/dev/full", "not a regular file"),
        ("", "empty"),
    ],
)
def test_unusable_paths_are_refused_in_one_line(path: str, why: str, tmp_path: Path) -> None:
    (tmp_path / "file").write_text("not a directory")
    with pytest.raises(DestinationError, match=why) as err:
        check_destination(path.format(tmp=tmp_path))
    assert "\n" not in str(err.value)
    assert no_probe_left(tmp_path)


@pytest.fixture
def read_only_mount() -> Iterator[Path]:
    folder = Path(tempfile.mkdtemp(prefix="pushwatch-ro-"))
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(folder)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    if mounted.returncode != 0:
        folder.rmdir()
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip() or mounted.returncode}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=False)
        folder.rmdir()


def test_a_read_only_file_system_is_refused(read_only_mount: Path) -> None:
    with pytest.raises(DestinationError, match="Read-only file system"):
        check_destination(read_only_mount / "x.mcap")


@pytest.fixture
def shared_folder() -> Iterator[Path]:
    """A folder another user can enter (pytest's tmp_path is private to root)."""
    folder = Path(tempfile.mkdtemp(prefix="pushwatch-perm-"))
    folder.chmod(0o755)
    try:
        yield folder
    finally:
        subprocess.run(["rm", "-rf", str(folder)], check=False)


def check_as_another_user(path: Path) -> str:
    """check_destination as a user without write permission there; the error, or "" if none.

    As root (CI), in a forked child that became ``nobody`` (root would pass every permission
    check; a fresh interpreter could not run as nobody, the venv's Python lives under /root).
    """
    if os.geteuid() != 0:  # we are such a user already: the folder must not be ours to write
        path.parent.chmod(0o555)
        try:
            return _error_of(path)
        finally:
            path.parent.chmod(0o755)
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: become nobody, check, say what happened, leave at once
        try:
            os.close(read)
            os.setgid(NOBODY)
            os.setuid(NOBODY)
            os.write(write, _error_of(path).encode() or b"-")
        finally:
            os._exit(0)
    os.close(write)
    with os.fdopen(read, "rb") as pipe:
        said = pipe.read().decode()
    os.waitpid(pid, 0)
    return "" if said == "-" else said


def _error_of(path: Path) -> str:
    try:
        check_destination(path)
    except DestinationError as err:
        return str(err)
    return ""


def test_no_write_permission_is_refused(shared_folder: Path) -> None:
    target = shared_folder / "x.mcap"
    assert "Permission denied" in check_as_another_user(target)
    assert "Permission denied" in check_as_another_user(shared_folder / "new" / "x.mcap")
    target.write_bytes(b"someone else's")
    target.chmod(0o644)
    assert "Permission denied" in check_as_another_user(target)
