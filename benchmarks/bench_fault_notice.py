"""How long a killed agent takes to be noticed by the others, and a restarted one to be back.

Runs `pushwatch run SCENARIO --faults pusher_restart --clock realtime` (pusher_l SIGKILLed at
10 s of simulation time, started again 2 s later) with the recorder on, and reads the recording:
every time is the recorder's receive clock, so the figures are wall time on one clock. From the
simulator's request to kill (the launcher sends SIGKILL on receiving it: an upper bound) to each
process's `peer_lost` event (the simulator's `process_lost`), and from the request to restart
(a fresh interpreter is then started) to `peer_back`. The baseline is the run's own control
period: a loss noticed within one period costs the team at most one tick of acting on it.

    .venv/bin/python benchmarks/bench_fault_notice.py [--rate R] [--runs N]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bus_schemas import codec  # noqa: E402
from bus_schemas import messages as m  # noqa: E402
from bus_schemas.keys import relative_key  # noqa: E402
from pushwatch.launch.report import last_report  # noqa: E402
from pushwatch.launch.spec import RunSpec, command  # noqa: E402
from pushwatch.recording import iter_messages  # noqa: E402

OBSERVERS = ("sim", "watcher", "pusher_r")


def one_run(scenario: str, rate: float, folder: Path, index: int) -> dict[str, dict[str, float]]:
    recording = folder / f"notice{index}.mcap"
    run_id = f"bench-notice-{index}"
    spec = RunSpec(
        scenario=scenario, faults="pusher_restart", clock="realtime", rate=rate, run_id=run_id,
        recording_path=str(recording), progress=False, json_report=True,
    )  # fmt: skip
    done = subprocess.run(command(spec), capture_output=True, text=True, check=False)
    summary = last_report(done.stdout)
    if not summary.success:
        raise SystemExit(f"run failed: {summary.reason}\n{done.stderr[-2000:]}")
    return notice_times(recording, run_id)


def notice_times(recording: Path, run_id: str) -> dict[str, dict[str, float]]:
    # When the recorder received each event: publish time (log time is simulation time).
    requests: dict[str, int] = {}
    lost: dict[str, int] = {}
    back: dict[str, int] = {}
    for msg in iter_messages(recording):
        topic = relative_key(msg.topic) or ""
        if not topic.startswith(("events/", "faults/sim")):
            continue
        event = codec.decode(m.Event, msg.payload)
        if event.kind in ("fault_kill", "fault_restart"):
            requests.setdefault(event.kind, msg.publish_time_ns)
        elif event.kind in ("peer_lost", "process_lost") and "pusher_l" in event.detail:
            lost.setdefault(event.source, msg.publish_time_ns)
        elif event.kind == "peer_back" and "pusher_l" in event.detail:
            back.setdefault(event.source, msg.publish_time_ns)
    kill_ns, restart_ns = requests["fault_kill"], requests["fault_restart"]
    return {
        "lost_ms": {p: (lost[p] - kill_ns) / 1e6 for p in OBSERVERS if p in lost},
        "back_ms": {p: (back[p] - restart_ns) / 1e6 for p in OBSERVERS if p in back},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper_static")
    parser.add_argument("--rate", type=float, default=4.0)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        runs = [one_run(args.scenario, args.rate, Path(tmp), i) for i in range(args.runs)]
    period_ms = 100.0 / args.rate  # 10 Hz control, paced at --rate
    table = Table(title=f"killed pusher_l noticed ({args.runs} realtime runs, rate {args.rate})")
    columns = ("observer", "lost: median ms", "lost: max ms", "back: median ms", "1 period")
    for column in columns:
        table.add_column(column, justify="right")
    for p in OBSERVERS:
        lost = [r["lost_ms"][p] for r in runs if p in r["lost_ms"]]
        back = [r["back_ms"][p] for r in runs if p in r["back_ms"]]
        table.add_row(
            p,
            f"{statistics.median(lost):.1f}" if lost else "-",
            f"{max(lost):.1f}" if lost else "-",
            f"{statistics.median(back):.1f}" if back else "-",
            f"{period_ms:.0f} ms",
        )
    Console().print(table)


if __name__ == "__main__":
    main()
