"""The main job's speed: `pushwatch run paper_static` in lockstep, against a no-bus baseline.

Prints, for the distributed run (simulator + watcher + two pushers as separate processes over
an embedded Zenoh router): wall time, real-time factor of the simulation itself (sim seconds
per wall second from tick 0 to the verdict), ticks per second, process start-up time, peak
memory and CPU time per process. Beside it, in the same run, the baseline: the same world and
the same strategy in ONE process with no bus (tests/harness/closed_loop.py), which is what a
single-process simulator such as ir-sim does.

    .venv/bin/python benchmarks/bench_run.py [--repeat N] [--scenario NAME] [--record]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.bytecode import compile_tree  # noqa: E402
from pushwatch.launch.report import RunReport, last_report  # noqa: E402
from pushwatch.launch.spec import RunSpec, command  # noqa: E402


def distributed(scenario: str, record: bool) -> RunReport:
    with tempfile.TemporaryDirectory() as tmp:
        return pushwatch_run(scenario, str(Path(tmp) / "bench.mcap") if record else None)


def pushwatch_run(scenario: str, record_to: str | None) -> RunReport:
    """`pushwatch run SCENARIO --json` (recording to ``record_to``, if given): its report."""
    spec = RunSpec(
        scenario=scenario,
        record=record_to is not None,
        recording_path=record_to,
        progress=False,
        json_report=True,
    )
    out = subprocess.run(command(spec), capture_output=True, text=True, cwd=ROOT, check=False)
    if out.returncode != 0:
        raise SystemExit(f"run failed ({out.returncode}): {out.stderr[-2000:]}")
    return last_report(out.stdout)


def figure(report: RunReport, key: str) -> float:
    """A number the run reported; the benchmark stops if the run did not measure it."""
    value = getattr(report, key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SystemExit(f"the run reported no {key}: {report}")
    return float(value)


def _known(value: float | None) -> float:
    return float("nan") if value is None else value


def baseline(scenario: str) -> dict[str, float]:
    from tests.harness.closed_loop import run

    started = time.perf_counter()
    result = run(scenario, 0)
    wall = time.perf_counter() - started
    return {
        "wall_time_s": wall,
        "real_time_factor": result.sim_time_s / wall,
        "ticks_per_s": result.ticks / wall,
        "sim_time_s": result.sim_time_s,
    }


def median(rows: list[dict[str, Any]], key: str) -> float:
    return statistics.median(float(r[key]) for r in rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--scenario", default="paper_static")
    parser.add_argument("--record", action="store_true", help="with the recorder running")
    args = parser.parse_args()
    compile_tree()  # start-up as a user's second run: bytecode cached (benchmarks/bytecode.py)
    runs = [distributed(args.scenario, args.record) for _ in range(args.repeat)]
    bases = [baseline(args.scenario) for _ in range(args.repeat)]
    table = Table(title=f"{args.scenario}, lockstep, median of {args.repeat}")
    table.add_column("figure")
    table.add_column("distributed (4 processes + router)", justify="right")
    table.add_column("baseline (1 process, no bus)", justify="right")
    for key, fmt in (
        ("sim_time_s", "{:.1f}"), ("wall_time_s", "{:.2f}"),
        ("real_time_factor", "{:.1f}"), ("ticks_per_s", "{:.0f}"),
    ):  # fmt: skip
        ours = statistics.median(figure(r, key) for r in runs)
        table.add_row(key, fmt.format(ours), fmt.format(median(bases, key)))
    startup = statistics.median(figure(r, "startup_s") for r in runs)
    table.add_row("startup_s", f"{startup:.2f}", "-")
    for proc in runs[0].peak_rss_mb:
        rss = statistics.median(_known(r.peak_rss_mb[proc]) for r in runs)
        cpu = statistics.median(_known(r.cpu_s[proc]) for r in runs)
        table.add_row(f"{proc}: peak RSS / CPU", f"{rss:.0f} MB / {cpu:.2f} s", "-")
    Console().print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
