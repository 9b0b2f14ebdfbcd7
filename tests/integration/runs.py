"""Running `pushwatch run` as a user would, from tests: own port, own run id, nothing left behind.

A test says what run it wants as a RunSpec (:func:`spec_for`), starts it with :func:`run`, and
reads the RunReport it printed from :attr:`RunResult.summary`.
"""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec

from pushwatch.launch.report import RunReport, last_report
from pushwatch.launch.spec import RunSpec, to_argv
from pushwatch.recording.mcap_reader import RecordedMessage

RUN_TIMEOUT_S = 240


@dataclass
class RunResult:
    returncode: int
    stdout: str
    stderr: str

    @property
    def summary(self) -> RunReport:
        """The report of `pushwatch run --json`, its last line; ReportError if there is none."""
        return last_report(self.stdout)

    def printed_keys(self) -> list[str]:
        """The keys of the JSON line as printed, defaults of the typed report aside."""
        last = self.stdout.strip().splitlines()[-1]
        return list(msgspec.json.decode(last, type=dict[str, Any]))


def spec_for(scenario: str, run_id: str, endpoint: str, **fields: Any) -> RunSpec:
    """A run as the tests start it: its own run id and router port, no display, the report."""
    return RunSpec(
        scenario=scenario,
        run_id=run_id,
        listen=endpoint,
        progress=False,
        json_report=True,
        **fields,
    )


def run(spec: RunSpec, timeout_s: float = RUN_TIMEOUT_S) -> RunResult:
    """`pushwatch run` of this spec, in a fresh interpreter (see :func:`pushwatch`)."""
    return pushwatch(*to_argv(spec), timeout_s=timeout_s)


async def at_tick(
    endpoint: str, run_id: str, launcher: subprocess.Popen[str], tick: int, act: Callable[[], None]
) -> tuple[int, list[int]]:
    """Listen to the run's clock as any tool could; ``act()`` once it has reached ``tick`` (a
    kill, a Ctrl-C: at a tick of the simulation, never at a wall time). Listens on until the
    launcher has ended. Returns the newest tick seen at ``act()`` and every tick seen."""
    from bus_schemas import codec
    from bus_schemas import messages as m
    from bus_schemas.keys import RunKeys
    from pushwatch.bus.zenoh_bus import BusConfig, BusError, open_bus

    loop = asyncio.get_running_loop()
    seen: list[int] = []
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while True:  # the launcher's router needs a moment to come up
        try:
            opened = open_bus(BusConfig(connect=(endpoint,)), loop)
            bus = opened.__enter__()
            break
        except BusError:
            if time.monotonic() > deadline or launcher.poll() is not None:
                raise
            await asyncio.sleep(0.1)
    try:
        bus.subscribe(
            RunKeys(run_id).clock,
            lambda _k, p: seen.append(codec.decode(m.ClockTick, p).header.tick),
        )
        while not seen or seen[-1] < tick:
            assert launcher.poll() is None, f"the run ended before tick {tick}"
            assert time.monotonic() < deadline, f"no tick {tick} seen"
            await asyncio.sleep(0.002)
        act()
        at = seen[-1]
        while launcher.poll() is None and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.2)  # the last ticks on their way to this session
        return at, list(seen)
    finally:
        opened.__exit__(None, None, None)


def figures(report: RunReport, volatile: set[str]) -> dict[str, Any]:
    """The report's figures but the volatile ones; each volatile name must be a figure."""
    values = msgspec.structs.asdict(report)
    assert volatile <= values.keys(), volatile - values.keys()
    return {key: value for key, value in values.items() if key not in volatile}


def pushwatch(
    *argv: str,
    timeout_s: float = RUN_TIMEOUT_S,
    cwd: Path | None = None,
    env: dict[str, str] | None = None,
) -> RunResult:
    """Run the CLI in a fresh interpreter (in ``cwd``, with ``env``: by default this process's);
    on timeout or failure the whole process group dies."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "pushwatch", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
        cwd=cwd,
        env=env,
    )
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise
    return RunResult(proc.returncode, out, err)


def processes_mentioning(text: str) -> list[int]:
    """PIDs whose command line contains ``text`` (e.g. a run id): to prove nothing is left over."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmdline:
            found.append(int(entry.name))
    return found


def wait_until_gone(text: str, timeout_s: float = 5.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while (left := processes_mentioning(text)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


def children_of(pid: int) -> list[int]:
    kids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        # the command name may contain spaces: fields after the last ')' are fixed
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid:
            kids.append(int(entry.name))
    return kids


def cmdline(pid: int) -> list[str]:
    """The argv of a live process, or [] if it has already gone."""
    try:
        raw = (Path("/proc") / str(pid) / "cmdline").read_bytes()
    except OSError:
        return []
    return raw.decode(errors="replace").split("\0")[:-1]


def recorded_payloads(path: Path, run_id: str) -> dict[str, list[bytes]]:
    """Every bus key's payloads in a recording of run ``run_id`` (keys relative to the run's
    prefix), as published; nothing if the file holds another run. Files of either topic form
    (``/sim/clock``, or older files' ``pushwatch/<run-id>/sim/clock``)."""
    from pushwatch.recording.mcap_reader import iter_messages
    from pushwatch.recording.topics import read_run_topics

    keys = read_run_topics(path, run_id).keys
    payloads: dict[str, list[bytes]] = {}
    for msg in iter_messages(path, keys=list(keys)):
        payloads.setdefault(keys[msg.topic], []).append(msg.payload)
    return payloads


def recorded_messages(path: Path, run_id: str) -> list[tuple[str, RecordedMessage]]:
    """Every bus message of run ``run_id`` in a recording, in log-time order, with its key
    relative to the run's prefix (files of either topic form)."""
    from pushwatch.recording.mcap_reader import iter_messages
    from pushwatch.recording.topics import read_run_topics

    keys = read_run_topics(path, run_id).keys
    return [(keys[msg.topic], msg) for msg in iter_messages(path, keys=list(keys))]


def recorded_scenes(path: Path) -> list[bytes]:
    """The derived ``/foxglove/scene`` payloads of a recording, in order."""
    from pushwatch.recording.mcap_reader import iter_messages
    from pushwatch.viz.scene import scene_topic

    return [msg.payload for msg in iter_messages(path, keys=[scene_topic])]
