"""No process of a campaign outlives it (issue 13): SIGTERM to `pushwatch hunt` / `sweep` ends
the command and every worker (and multiprocessing's resource tracker) with it; a worker whose
parent is SIGKILLed ends by itself."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.integration.runs import children_of

START_TIMEOUT_S = 60.0  # the command up and one worker warm, on a loaded 2-core machine
GONE_TIMEOUT_S = 10.0


def in_session(sid: int) -> list[int]:
    """The live processes of session ``sid`` (the command was started as its leader)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z" and int(fields[3]) == sid:  # state, ppid, pgrp, session
            found.append(int(entry.name))
    return found


def start(*argv: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "pushwatch", *argv],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        start_new_session=True,
    )  # fmt: skip


def wait_for_workers(proc: subprocess.Popen[bytes], count: int) -> list[int]:
    """The command's children once ``count`` of them run (workers, resource tracker)."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        kids = children_of(proc.pid)
        if len(kids) >= count:
            time.sleep(3.0)  # let a worker be inside a run, not only warming up
            return kids
        time.sleep(0.2)
    raise AssertionError(f"fewer than {count} children after {START_TIMEOUT_S} s")


def left_after(sid: int) -> list[int]:
    deadline = time.monotonic() + GONE_TIMEOUT_S
    while (left := in_session(sid)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


@pytest.fixture
def cleanup() -> Iterator[list[subprocess.Popen[bytes]]]:
    started: list[subprocess.Popen[bytes]] = []
    yield started
    for proc in started:  # on failure too: nothing of the session survives the test
        for pid in in_session(proc.pid):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        proc.wait(timeout=GONE_TIMEOUT_S)


def hunt(out: Path) -> tuple[str, ...]:
    return ("hunt", "paper_static", "--runs", "50", "--jobs", "1", "--out", str(out),
            "--no-progress")  # fmt: skip


def test_sigterm_to_a_hunt_ends_it_and_every_worker(
    tmp_path: Path, cleanup: list[subprocess.Popen[bytes]]
) -> None:
    proc = start(*hunt(tmp_path / "hunt"))
    cleanup.append(proc)
    wait_for_workers(proc, 2)  # the warm worker and the resource tracker
    os.kill(proc.pid, signal.SIGTERM)
    assert proc.wait(timeout=GONE_TIMEOUT_S) == 143
    assert left_after(proc.pid) == []
    assert proc.stderr is not None
    assert "interrupted; run it again" in proc.stderr.read().decode()


def test_sigterm_to_a_sweep_ends_it_and_every_worker(
    tmp_path: Path, cleanup: list[subprocess.Popen[bytes]]
) -> None:
    proc = start("sweep", "paper_static", "--drop", "0,0.3", "--seeds", "3", "--jobs", "1",
                 "--out", str(tmp_path / "sweep"), "--no-progress")  # fmt: skip
    cleanup.append(proc)
    wait_for_workers(proc, 2)
    os.kill(proc.pid, signal.SIGTERM)
    assert proc.wait(timeout=GONE_TIMEOUT_S) == 143
    assert left_after(proc.pid) == []


def test_workers_end_by_themselves_when_the_hunt_is_killed(
    tmp_path: Path, cleanup: list[subprocess.Popen[bytes]]
) -> None:
    proc = start(*hunt(tmp_path / "hunt"))
    cleanup.append(proc)
    kids = wait_for_workers(proc, 2)
    os.kill(proc.pid, signal.SIGKILL)  # no handler runs: only the workers' own watch can help
    proc.wait(timeout=GONE_TIMEOUT_S)
    assert left_after(proc.pid) == [], f"children were {kids}"
