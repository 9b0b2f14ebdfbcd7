"""Hunt throughput beside the sweep's, on this machine: runs per second and wall per run.

Both as a user starts them (`pushwatch hunt` / `pushwatch sweep`, fresh interpreters, warm
composed workers, `--jobs J`), alternating, each timed whole (start-up, the pool, the runs,
the report). The sweep is the baseline: N runs of `paper_static` at 30 % perception loss; the
hunt draws N cases from the survivable space (every case's plan different, the determinism
check off: `--check-every` beyond N), then with `--worlds`. The hunt's runs/s is over its
drawing phase (`hunting_s` in its report): keeping failures (two recorded runs each, one
failure at a time) and shrinking come after it and depend on what was found, so the whole
command's wall is printed beside it.

    .venv/bin/python benchmarks/bench_hunt.py [--runs N] [--jobs J] [--repeat R]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]


def timed(argv: list[str]) -> tuple[float, dict[str, object]]:
    started = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "pushwatch", *argv], capture_output=True, text=True, check=False
    )
    wall = time.monotonic() - started
    if done.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(argv)}: exit {done.returncode}\n{done.stderr[-2000:]}")
    return wall, json.loads(done.stdout.strip().splitlines()[-1])


def sweep(runs: int, jobs: int, out: Path) -> tuple[float, dict[str, object]]:
    return timed([
        "sweep", "paper_static", "--drop", "0.3", "--seeds", str(runs), "--jobs", str(jobs),
        "--out", str(out), "--no-progress", "--json",
    ])  # fmt: skip


def hunt(runs: int, jobs: int, out: Path, *extra: str) -> tuple[float, dict[str, object]]:
    return timed([
        "hunt", "paper_static", "--runs", str(runs), "--jobs", str(jobs), "--out", str(out),
        "--check-every", str(runs + 1), "--shrink-budget", "0", "--no-progress", "--json",
        *extra,
    ])  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args()
    walls: dict[str, list[float]] = {"sweep": [], "hunt": [], "hunt --worlds": []}
    run_walls: dict[str, list[float]] = {"hunt": [], "hunt --worlds": []}
    hunting: dict[str, list[float]] = {"hunt": [], "hunt --worlds": []}
    kept: dict[str, list[int]] = {"hunt": [], "hunt --worlds": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeat):
            base = Path(tmp) / str(r)
            walls["sweep"].append(sweep(args.runs, args.jobs, base / "sweep")[0])
            for name, extra in (("hunt", ()), ("hunt --worlds", ("--worlds",))):
                wall, doc = hunt(args.runs, args.jobs, base / name.replace(" ", ""), *extra)
                walls[name].append(wall)
                run_walls[name].append(float(doc["mean_run_wall_s"]))  # type: ignore[arg-type]
                hunting[name].append(float(doc["hunting_s"]))  # type: ignore[arg-type]
                kept[name].append(len(doc["failures"]))  # type: ignore[arg-type]
    table = Table(
        title=f"{args.runs} runs, --jobs {args.jobs}, medians of {args.repeat} (whole commands)"
    )
    for col in ("campaign", "wall s", "runs/s", "× sweep", "mean wall per run s", "failures kept"):
        table.add_column(col, justify="right")
    baseline = args.runs / statistics.median(walls["sweep"])
    for name, values in walls.items():
        drawing = hunting.get(name, values)  # the sweep: its whole command
        rate = args.runs / statistics.median(drawing)
        per_run = f"{statistics.median(run_walls[name]):.2f}" if name in run_walls else "–"
        whole = f"{statistics.median(values):.1f}"
        if name in hunting:
            whole = f"{statistics.median(drawing):.1f} (whole {whole})"
        table.add_row(
            name, whole, f"{rate:.2f}", f"{rate / baseline:.2f}", per_run,
            str(statistics.median(kept[name])) if name in kept else "–",
        )  # fmt: skip
    Console().print(table)


if __name__ == "__main__":
    main()
