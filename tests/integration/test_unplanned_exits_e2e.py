"""Issue 11, item 2: a process killed from outside the plan (a chaos tool, an operator's kill -9).

The kill comes at a tick seen on the bus, never at a wall time: the test listens to the run's
clock as any tool could, and sends SIGKILL to the agent once the clock has reached the tick.
With ``--restart on-failure`` (the default) the agent is started again and rejoins as a planned
restart does; with ``--restart never`` the run ends honestly: exit 1, the simulated time it
reached, a reason naming the process and the signal.
"""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from bus_schemas import messages as m
from pushwatch.launch.report import RunReport, last_report
from pushwatch.launch.spec import command
from tests.integration.runs import (
    RUN_TIMEOUT_S,
    at_tick,
    children_of,
    cmdline,
    processes_mentioning,
    spec_for,
    wait_until_gone,
)
from tests.integration.test_process_faults_e2e import Recorded, moving

KILL_AT_TICK = 80  # 8 s of simulation: the formation is pushing the box
PERIOD_S = 0.1  # paper_static's control period (10 Hz)


@dataclass
class Killed:
    """A run whose agent was killed from outside: what the test saw and what the run said."""

    returncode: int
    report: RunReport
    stderr: str
    tick_at_kill: int  # the newest clock tick the test had seen when it sent the signal
    last_tick_seen: int  # the newest clock tick the test saw in the whole run


def _child_pid(launcher_pid: int, victim: str) -> int | None:
    for pid in children_of(launcher_pid):
        argv = cmdline(pid)
        if "agent" in argv and victim in argv:
            return pid
    return None


def killed_run(run_id: str, endpoint: str, tmp_path: Path, victim: str, **fields: Any) -> Killed:
    spec = spec_for(
        "paper_static", run_id, endpoint, recording_path=str(tmp_path / "run.mcap"), **fields
    )
    err_path = tmp_path / "stderr.txt"
    with err_path.open("w") as err:
        launcher = subprocess.Popen(
            command(spec), stdout=subprocess.PIPE, stderr=err, stdin=subprocess.DEVNULL,
            text=True, start_new_session=True,
        )  # fmt: skip
        try:

            def kill() -> None:
                pid = _child_pid(launcher.pid, victim)
                assert pid is not None, f"no {victim} process"
                os.kill(pid, signal.SIGKILL)

            at, seen = asyncio.run(at_tick(endpoint, run_id, launcher, KILL_AT_TICK, kill))
            out, _ = launcher.communicate(timeout=RUN_TIMEOUT_S)
        finally:
            if launcher.poll() is None:
                os.killpg(launcher.pid, signal.SIGKILL)
                launcher.communicate()
    assert wait_until_gone(run_id) == [], "processes outlived the run"
    assert processes_mentioning(run_id) == []
    stderr = err_path.read_text()
    return Killed(launcher.returncode, last_report(out), stderr, at, max(seen))


@pytest.mark.parametrize("victim", ["pusher_l", "watcher"])
def test_an_agent_killed_from_outside_is_restarted_and_the_box_is_delivered(
    victim: str, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    run = killed_run(run_id, endpoint, tmp_path, victim)  # --restart on-failure: the default
    report = run.report
    assert run.returncode == 0, (report, run.stderr[-3000:])
    assert report.success is True, report
    assert report.obstacle_collisions == 0 and report.wheel_limit_violations == 0
    assert report.deterministic is False  # an unplanned loss: the path depended on its timing
    # The summary lists the exit and the restart.
    [exit_] = report.unplanned_exits
    assert (exit_.process, exit_.signal, exit_.exit_code) == (victim, "SIGKILL", None)
    assert exit_.restarted is True and exit_.rejoin_s is not None and exit_.rejoin_s > 0
    # Two lives on the bus: the second numbers from 0 again, from where the run was.
    rec = Recorded(tmp_path / "run.mcap", run_id)
    commands = rec.commands(victim)
    starts = [i for i, c in enumerate(commands) if c.header.seq == 0]
    assert len(starts) == 2
    last_answer = commands[starts[1] - 1].header.tick  # the first life's last command
    first_answer = commands[starts[1]].header.tick  # the second life's first
    # Killed after tick_at_kill was out: it may not have answered that one yet.
    assert last_answer >= run.tick_at_kill - 1 and first_answer > last_answer
    # The time of the exit is the run's when it died: in lockstep the simulator cannot go on
    # more than one tick past the last answer of an agent it waits for.
    assert round(exit_.sim_time_s / PERIOD_S) - last_answer in (0, 1), (exit_, last_answer)
    lives = [commands[i] for i in starts]
    if victim != "watcher":  # a pusher's first tick: no history to act on (the watcher
        assert not moving(lives[1])  # acts on its own sensors alone: it drives on at once)
    # ...and the team moved on after it: the formation pushes again.
    after = [c for c in rec.commands("pusher_r") if c.header.tick > lives[1].header.tick + 1]
    assert any(moving(c) for c in after)


def test_with_restart_never_the_run_ends_honestly_at_the_kill(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    run = killed_run(run_id, endpoint, tmp_path, "pusher_l", restart="never")
    report = run.report
    assert run.returncode == 1, (report, run.stderr[-3000:])
    assert report.success is False
    assert "pusher_l" in report.reason and "SIGKILL" in report.reason, report.reason
    # The simulated time the run reached: the last clock tick it published (the recording's, and
    # what a listener saw), which in lockstep is the kill's tick or the one after it.
    rec = Recorded(tmp_path / "run.mcap", run_id)
    last_clock = rec.decoded(m.ClockTick, "sim/clock")[-1]
    assert report.sim_time_s == pytest.approx(last_clock.sim_time_ns / 1e9)
    assert report.sim_time_s > 0 and last_clock.header.tick == run.last_tick_seen
    last_answer = rec.commands("pusher_l")[-1].header.tick
    assert last_clock.header.tick - last_answer in (0, 1)  # it waited for pusher_l
    assert last_answer >= run.tick_at_kill - 1  # killed after tick_at_kill was out
    [exit_] = report.unplanned_exits
    assert (exit_.process, exit_.signal, exit_.restarted) == ("pusher_l", "SIGKILL", False)
    assert exit_.sim_time_s == report.sim_time_s


def test_an_agent_started_with_a_dead_launchers_parent_pid_says_so_at_once(
    run_id: str, endpoint: str
) -> None:
    """The argv of a dead run's agent, copied by hand: one line and exit 2, not a 60 s hang."""
    gone = subprocess.Popen(["true"])
    gone.wait()
    argv = [
        "agent", "pusher_l", "paper_static", "--run-id", run_id, "--connect", endpoint,
        "--connect-timeout-s", "60", "--parent-pid", str(gone.pid),
    ]  # fmt: skip
    done = subprocess.run(
        command_of(argv), capture_output=True, text=True, timeout=30, stdin=subprocess.DEVNULL
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "--parent-pid" in lines[0] and str(gone.pid) in lines[0], lines


def command_of(argv: list[str]) -> list[str]:
    import sys

    return [sys.executable, "-m", "pushwatch", *argv]


def test_composed_a_node_that_fails_is_restarted_as_a_task(
    run_id: str, endpoint: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Composed, every node is a task of this one process: a node that ends with a failure is
    started again as a task, from the same argv with --first-tick (an outside kill of the one
    process is the whole run: nothing is left to supervise it). The failure is the one a node
    really ends with (process.Failed: exit 1), raised by pusher_l's first life at a tick."""
    from pushwatch.launch.launcher import execute
    from pushwatch.nodes.pusher import Pusher

    step = Pusher.step
    failed: list[int] = []

    def failing_step(self: Pusher, tick: int) -> None:
        if self.name == "pusher_l" and tick == KILL_AT_TICK and not failed:
            failed.append(tick)
            self.control.failure = "failed on purpose (test)"
            self.control.finished.set()  # its life ends with process.Failed: exit 1
            return
        step(self, tick)

    monkeypatch.setattr(Pusher, "step", failing_step)
    spec = spec_for("paper_static", run_id, endpoint, placement="composed", record=False)
    code, report = execute(spec)
    assert failed == [KILL_AT_TICK]
    assert code == 0 and report is not None and report.success is True, report
    assert report.obstacle_collisions == 0 and report.wheel_limit_violations == 0
    [exit_] = report.unplanned_exits
    assert (exit_.process, exit_.signal, exit_.exit_code, exit_.restarted) == (
        "pusher_l", None, 1, True
    )  # fmt: skip
    assert exit_.rejoin_s is not None
    assert KILL_AT_TICK * PERIOD_S <= exit_.sim_time_s <= (KILL_AT_TICK + 2) * PERIOD_S
