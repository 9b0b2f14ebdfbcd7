"""What an agent killed from outside the plan costs a run: time to restart, delivery, deviation.

Each run is `pushwatch run SCENARIO` (the default `--restart on-failure`); this script listens
to the run's clock as a chaos tool could and, once the clock shows tick --at, sends SIGKILL to
the victim's process. It times the kill (this script's clock) to the victim's first wheel
command of its new life (numbered from 0 again) heard by this script: the time to restart, a
fresh interpreter with zenoh, numpy and the strategy imported included. Beside it, what the
report says the launcher saw (exit seen -> first command), and delivery, time to goal and the
deviation. Baselines in the same table, the same clock and rate: the run without any kill, and
the fault plan's planned kill (`pusher_restart`: pusher_l killed at 10 s, back 2 s later).

    .venv/bin/python benchmarks/bench_restart.py [--runs N] [--rate R] [--at TICK]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bus_schemas import codec  # noqa: E402
from bus_schemas import messages as m  # noqa: E402
from bus_schemas.keys import RunKeys  # noqa: E402
from pushwatch.bus.zenoh_bus import BusConfig, BusError, open_bus  # noqa: E402
from pushwatch.launch.launcher import free_loopback_endpoint  # noqa: E402
from pushwatch.launch.report import RunReport, last_report  # noqa: E402
from pushwatch.launch.spec import Clock, RunSpec, command  # noqa: E402


@dataclass
class Result:
    report: RunReport
    restart_s: float | None  # kill -> the victim's first command of its new life, heard here


@dataclass(frozen=True)
class Case:
    label: str
    clock: Clock
    victim: str | None = None  # killed from outside at --at
    faults: str | None = None


def one_run(case: Case, rate: float, at_tick: int, index: int) -> Result:
    run_id = f"bench-restart-{os.getpid()}-{index}"
    endpoint = free_loopback_endpoint()
    spec = RunSpec(
        scenario="paper_static", clock=case.clock, rate=rate, faults=case.faults, record=False,
        run_id=run_id, listen=endpoint, progress=False, json_report=True,
    )  # fmt: skip
    launcher = subprocess.Popen(
        command(spec), stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        restart_s = None
        if case.victim is not None:
            restart_s = asyncio.run(kill_at(endpoint, run_id, launcher, case.victim, at_tick))
        out, _ = launcher.communicate(timeout=600)
    finally:
        if launcher.poll() is None:
            os.killpg(launcher.pid, signal.SIGKILL)
            launcher.communicate()
    return Result(last_report(out), restart_s)


async def kill_at(
    endpoint: str, run_id: str, launcher: subprocess.Popen[str], victim: str, tick: int
) -> float | None:
    loop = asyncio.get_running_loop()
    keys = RunKeys(run_id)
    newest = [-1]
    killed_at: list[float] = []
    back_at: list[float] = []

    def on_clock(_key: str, payload: bytes) -> None:
        newest[0] = codec.decode(m.ClockTick, payload).header.tick

    def on_command(_key: str, payload: bytes) -> None:
        if killed_at and not back_at and codec.decode(m.WheelCommand, payload).header.seq == 0:
            back_at.append(time.monotonic())

    for _ in range(300):  # the launcher's router needs a moment to come up
        try:
            with open_bus(BusConfig(connect=(endpoint,)), loop) as bus:
                bus.subscribe(keys.clock, on_clock)
                bus.subscribe(keys.command(victim), on_command)
                while newest[0] < tick:
                    if launcher.poll() is not None:
                        return None
                    await asyncio.sleep(0.002)
                pid = victim_pid(launcher.pid, victim)
                killed_at.append(time.monotonic())
                os.kill(pid, signal.SIGKILL)
                while not back_at and launcher.poll() is None:
                    await asyncio.sleep(0.005)
            break
        except BusError:
            await asyncio.sleep(0.1)
    return back_at[0] - killed_at[0] if back_at else None


def victim_pid(launcher_pid: int, victim: str) -> int:
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        if ppid == launcher_pid and b"agent" in argv and victim.encode() in argv:
            return int(entry.name)
    raise SystemExit(f"no {victim} process")


def _median(values: list[float], scale: float = 1.0, fmt: str = "{:.2f}") -> str:
    return fmt.format(statistics.median(values) * scale) if values else "-"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--rate", type=float, default=4.0, help="the realtime runs' pace")
    parser.add_argument("--at", type=int, default=100, help="the tick of the outside kill")
    args = parser.parse_args()
    cases = [
        Case("lockstep, no kill", "lockstep"),
        Case("lockstep, planned pusher_restart", "lockstep", faults="pusher_restart"),
        Case("lockstep, pusher_l kill -9", "lockstep", victim="pusher_l"),
        Case("lockstep, watcher kill -9", "lockstep", victim="watcher"),
        Case(f"realtime x{args.rate:g}, no kill", "realtime"),
        Case(f"realtime x{args.rate:g}, pusher_l kill -9", "realtime", victim="pusher_l"),
    ]
    table = Table(
        title=f"an agent killed from outside at tick {args.at} (paper_static, seed 0, "
        f"median of {args.runs}; --restart on-failure)"
    )
    for column in (
        "run", "delivered", "kill -> publishing (s)", "exit seen -> rejoined (s)",
        "time to goal (s)", "mean dev (mm)", "max dev (mm)", "collisions",
    ):  # fmt: skip
        table.add_column(column, justify="right")
    index = 0
    for case in cases:
        results = []
        for _ in range(args.runs):
            results.append(one_run(case, args.rate, args.at, index))
            index += 1
        reports = [r.report for r in results]
        delivered = [r for r in reports if r.success]
        rejoins = [e.rejoin_s for r in reports for e in r.unplanned_exits if e.rejoin_s is not None]
        table.add_row(
            case.label,
            f"{len(delivered)}/{len(reports)}",
            _median([r.restart_s for r in results if r.restart_s is not None]),
            _median(rejoins),
            _median([r.sim_time_s for r in delivered], fmt="{:.1f}"),
            _median([r.mean_deviation_m or 0.0 for r in delivered], 1000, "{:.1f}"),
            _median([r.max_deviation_m or 0.0 for r in delivered], 1000, "{:.1f}"),
            str(sum(r.obstacle_collisions for r in reports)),
        )
    Console(width=170).print(table)


if __name__ == "__main__":
    main()
