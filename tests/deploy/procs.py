"""Starting pushwatch's processes by hand, as the multi-host guide (deploy/README.md) does.

Every process runs in its own session (process group) with its output in a log file, and
:class:`Processes` ends whatever is still running when the test ends, passed or failed.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import PUSHERS, WATCHER, RunKeys, topic_of
from pushwatch.recording import iter_messages

REPO = Path(__file__).resolve().parents[2]
DEPLOY = REPO / "deploy"
PYTHON = sys.executable
TEAM = ("recorder", "sim", WATCHER, *PUSHERS)
RUN_TIMEOUT_S = 60.0
STOP_GRACE_S = 3.0


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen[bytes]
    log: Path

    def output(self, tail: int = 3000) -> str:
        try:
            return self.log.read_text(errors="replace")[-tail:]
        except OSError:
            return ""


@dataclass
class Processes:
    """Processes of one test; :meth:`stop_all` (the fixture's finalizer) leaves none behind."""

    logs: Path
    procs: list[Proc] = field(default_factory=list)

    def start(self, name: str, argv: Sequence[str], *, prefix: Sequence[str] = ()) -> Proc:
        """``prefix`` runs the command elsewhere, e.g. ``ip netns exec NS``."""
        self.logs.mkdir(parents=True, exist_ok=True)
        log = self.logs / f"{name}.log"
        with log.open("wb") as out:
            popen = subprocess.Popen(
                [*prefix, *argv],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                cwd=REPO,
            )
        proc = Proc(name, popen, log)
        self.procs.append(proc)
        return proc

    def pushwatch(self, name: str, *args: str, prefix: Sequence[str] = ()) -> Proc:
        return self.start(name, [PYTHON, "-m", "pushwatch", *args], prefix=prefix)

    def wait_for_output(self, proc: Proc, text: str, timeout_s: float = 20.0) -> None:
        deadline = time.monotonic() + timeout_s
        while text not in proc.output(100_000):
            if proc.popen.poll() is not None:
                raise AssertionError(
                    f"{proc.name} exited ({proc.popen.returncode}):\n{proc.output()}"
                )
            if time.monotonic() > deadline:
                raise AssertionError(f"{proc.name}: no {text!r} in {timeout_s} s:\n{proc.output()}")
            time.sleep(0.02)

    def wait(self, procs: Sequence[Proc], timeout_s: float = RUN_TIMEOUT_S) -> dict[str, int]:
        """Exit codes of ``procs``; fails, with their logs, if one is still running after the timeout."""
        deadline = time.monotonic() + timeout_s
        codes: dict[str, int] = {}
        for proc in procs:
            try:
                codes[proc.name] = proc.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                raise AssertionError(
                    f"{proc.name} still running after {timeout_s} s\n{self.report()}"
                ) from None
        return codes

    def report(self) -> str:
        return "\n".join(f"--- {p.name} (exit {p.popen.poll()}):\n{p.output()}" for p in self.procs)

    def stop_all(self) -> None:
        """SIGTERM to every process group still running, SIGKILL after a grace period."""
        running = [p for p in self.procs if p.popen.poll() is None]
        for proc in running:
            _signal_group(proc.popen.pid, signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for proc in running:
            try:
                proc.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(proc.popen.pid, signal.SIGKILL)
                proc.popen.wait()


def _signal_group(pid: int, sig: signal.Signals) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(pid, sig)  # its own session: the group id is its pid


def start_team(
    procs: Processes,
    run_id: str,
    endpoint: str,
    recording: Path,
    *,
    configs: dict[str, Path] | None = None,
    prefixes: dict[str, Sequence[str]] | None = None,
    scenario: str = "paper_static",
    robots: Sequence[str] = (WATCHER, *PUSHERS),
) -> dict[str, Proc]:
    """The recorder, the simulator and an agent per robot (by default the table form's three),
    each started on its own as on its host."""

    def common(name: str) -> list[str]:
        args = ["--run-id", run_id, "--connect", endpoint, "--mode", "client"]
        if configs is not None:
            args += ["--zenoh-config", str(configs[name])]
        return args

    argv = {
        "recorder": ["record", str(recording), *common("recorder"), "--scenario", scenario],
        "sim": ["sim", scenario, *common("sim"), "--wait-for", "recorder"],
    }
    for robot in robots:
        argv[robot] = ["agent", robot, scenario, *common(robot)]
    prefixes = prefixes or {}
    return {
        name: procs.pushwatch(name, *argv[name], prefix=prefixes.get(name, ())) for name in argv
    }


def recorded_summary(recording: Path, run_id: str) -> m.RunSummary:
    topic = topic_of(RunKeys(run_id).summary)
    found = [codec.decode(m.RunSummary, r.payload) for r in iter_messages(recording, keys=[topic])]
    assert len(found) == 1, f"{len(found)} summaries in {recording}"
    return found[0]


def assert_delivered(summary: m.RunSummary) -> None:
    assert summary.success, summary
    assert summary.reason == "box delivered to the truck", summary
    assert summary.obstacle_collisions == 0
    assert summary.wheel_limit_violations == 0
    assert summary.deterministic, "a lockstep deadline tripped"
