"""Campaign throughput: the same runs on local warm workers and on a two-node Ray cluster.

Starts the tests' Ray cluster (tests/cluster/ray_cluster.py: two `ray start` nodes of one CPU
each in two network namespaces, token authentication on; needs root for `ip netns`), then,
alternating, drives the same N composed runs of a scenario (no recording, as a sweep or hunt
makes them) from the head's namespace through `open_pool`: locally (`--jobs 2`, WarmPool) and
with `--ray HEAD:PORT` (RayPool; the cluster's 2 CPUs). After one warm-up run per slot (both
pools keep warm processes), it prints per pool, medians over the repeats (the nodes run in
this script's own session, not each in one of its own as in the tests: Linux autogroups give
every session an equal share of a loaded machine, which would hand the two nodes twice the
local pool's share — measured: Ray "44 % faster" that way):

- throughput (runs/s) and the Ray pool's overhead against the local one;
- per-run cost: the run's own wall time inside its worker (run_in_this_process);
- per-task overhead: what the driver waited for a run beyond the run itself (packing,
  scheduling, transfer, landing);
- CPU seconds per run of every process involved (local: the driver and its workers; Ray:
  every process of both nodes, the driver, raylets, GCS and workers included): the overhead
  that does not depend on the share of a loaded machine the scheduler gives each pool;
- the driver's CPU time per run (what limits how many nodes one driver can feed);
- Ray's floor: the round trip of an empty task, one at a time and 200 at once, and the CPU
  the two idle nodes burn (raylets, GCS, monitors): a cost per node and second, not per run.

    sudo .venv/bin/python benchmarks/bench_ray.py [--runs 16] [--repeat 3] [--scenario NAME]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pushwatch.launch.report import last_report  # noqa: E402
from pushwatch.launch.spec import RunSpec  # noqa: E402
from pushwatch.launch.workers import add_pool_arguments, open_pool  # noqa: E402

EMPTY_TASKS = 200
IDLE_S = 5.0


def specs(scenario: str, runs: int, first_seed: int) -> list[RunSpec]:
    return [
        RunSpec(
            scenario=scenario,
            seed=first_seed + i,
            placement="composed",
            record=False,
            progress=False,
            json_report=True,
        )
        for i in range(runs)
    ]


def _cpu_s(pid: str) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def _parent(pid: str) -> str:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1]


def cpu_of(namespaces: list[str]) -> float:
    """CPU seconds so far of every process in these network namespaces, or, without any, of
    this process and its descendants: what a campaign costs, whatever the machine's load."""
    inodes = {os.stat(f"/run/netns/{name}").st_ino for name in namespaces}
    pids = [p for p in os.listdir("/proc") if p.isdigit()]
    mine, total = {str(os.getpid())}, 0.0
    for pid in sorted(pids, key=int):  # parents before children, mostly
        try:
            if inodes:
                if os.stat(f"/proc/{pid}/ns/net").st_ino in inodes:
                    total += _cpu_s(pid)
            elif pid in mine or _parent(pid) in mine:
                mine.add(pid)
                total += _cpu_s(pid)
        except (OSError, IndexError, ValueError):  # gone meanwhile
            continue
    return total


def drive(pool_argv: list[str], scenario: str, runs: int, namespaces: list[str]) -> dict[str, Any]:
    """In the head's namespace: open the pool, warm it, time ``runs`` runs through it."""
    parser = argparse.ArgumentParser()
    add_pool_arguments(parser)
    args = parser.parse_args(pool_argv)
    started = time.perf_counter()
    pool = open_pool(args)
    open_s = time.perf_counter() - started

    def timed(spec: RunSpec) -> tuple[float, float, int | None, str]:
        began = time.perf_counter()
        code, out, err, run_s = pool.run(spec)
        if code not in (0, 1):
            raise SystemExit(f"run {spec.seed} failed ({code}): {err[-2000:]}")
        report = last_report(out)
        return time.perf_counter() - began, run_s, report.ticks, repr(report.mean_deviation_m)

    try:
        with ThreadPoolExecutor(args.jobs) as threads:
            list(threads.map(timed, specs(scenario, args.jobs, 10_000)))  # one per slot: warm
            cpu0, all0, wall0 = time.process_time(), cpu_of(namespaces), time.perf_counter()
            done = list(threads.map(timed, specs(scenario, runs, 0)))
            wall_s, cpu_s = time.perf_counter() - wall0, time.process_time() - cpu0
            all_cpu_s = cpu_of(namespaces) - all0
        floor = empty_tasks() if args.ray else {}
        if namespaces:  # what the cluster burns with nothing to do: raylets, GCS, monitors
            idle0 = cpu_of(namespaces)
            time.sleep(IDLE_S)
            floor["idle_cores"] = (cpu_of(namespaces) - idle0) / IDLE_S
    finally:
        pool.close()
    return {
        "slots": args.jobs,
        "open_s": open_s,
        "wall_s": wall_s,
        "driver_cpu_s": cpu_s,
        "all_cpu_s": all_cpu_s,
        "waited_s": [d[0] for d in done],
        "run_s": [d[1] for d in done],
        "outcomes": [[d[2], d[3]] for d in done],
        **floor,
    }


def _nothing() -> None:
    return None


def empty_tasks() -> dict[str, float]:
    """Ray's own cost of a task, nothing in it: one at a time, then many at once."""
    import ray

    nothing = ray.remote(num_cpus=1)(_nothing)
    ray.get([nothing.remote() for _ in range(4)])  # warm
    began = time.perf_counter()
    for _ in range(50):
        ray.get(nothing.remote())
    serial = (time.perf_counter() - began) / 50
    began = time.perf_counter()
    ray.get([nothing.remote() for _ in range(EMPTY_TASKS)])
    many = (time.perf_counter() - began) / EMPTY_TASKS
    return {"empty_task_round_trip_s": serial, "empty_task_at_once_s": many}


# ---- the side that starts the cluster and prints


def measure(args: argparse.Namespace) -> dict[str, list[dict[str, Any]]]:
    from tests.cluster.ray_cluster import HEAD, NODE, RayCluster
    from tests.deploy.netns import Lab, check_available
    from tests.deploy.procs import Processes

    check_available()
    print(f"load average at the start: {os.getloadavg()[0]:.1f}", file=sys.stderr)
    logs = Path(tempfile.mkdtemp(prefix="bench_ray-"))  # the nodes' output; gone at the end
    cluster = RayCluster(Lab(hosts=(HEAD, NODE)), Processes(logs), own_sessions=False)
    rows: dict[str, list[dict[str, Any]]] = {"local": [], "ray": []}
    pools = {"local": ["--jobs", "2"], "ray": ["--ray", cluster.address]}
    # CPU counted: the local driver and its workers; for Ray every process of both nodes.
    namespaces = {"local": [], "ray": [cluster.lab.ns(HEAD), cluster.lab.ns(NODE)]}
    try:
        cluster.lab.build()
        began = time.perf_counter()
        cluster.start()
        print(f"two-node cluster up in {time.perf_counter() - began:.1f} s", file=sys.stderr)
        for rep in range(args.repeat):
            for name in ("local", "ray") if rep % 2 == 0 else ("ray", "local"):
                argv = [sys.executable, __file__, "--drive", json.dumps(pools[name]),
                        "--scenario", args.scenario, "--runs", str(args.runs),
                        "--namespaces", ",".join(namespaces[name])]  # fmt: skip
                done = cluster.run(argv, timeout_s=1800)
                if done.returncode != 0:
                    raise SystemExit(f"{name} driver failed:\n{done.stderr[-3000:]}")
                rows[name].append(json.loads(done.stdout.splitlines()[-1]))
                print(f"  {name} #{rep + 1}: {rows[name][-1]['wall_s']:.2f} s", file=sys.stderr)
    finally:
        cluster.stop()
        shutil.rmtree(logs, ignore_errors=True)
    print(f"load average at the end: {os.getloadavg()[0]:.1f}", file=sys.stderr)
    return rows


def summary(rows: list[dict[str, Any]], runs: int) -> dict[str, float]:
    def med(values: list[float]) -> float:
        return statistics.median(values)

    waited = [w - r for row in rows for w, r in zip(row["waited_s"], row["run_s"], strict=True)]
    figures = {
        "runs_per_s": med([runs / row["wall_s"] for row in rows]),
        "wall_s": med([row["wall_s"] for row in rows]),
        "open_s": med([row["open_s"] for row in rows]),
        "run_s": med([r for row in rows for r in row["run_s"]]),
        "task_overhead_s": med(waited),
        "driver_cpu_per_run_s": med([row["driver_cpu_s"] / runs for row in rows]),
        "cpu_per_run_s": med([row["all_cpu_s"] / runs for row in rows]),
    }
    for key in ("empty_task_round_trip_s", "empty_task_at_once_s", "idle_cores"):
        if key in rows[0]:
            figures[key] = med([row[key] for row in rows])
    return figures


def report(rows: dict[str, list[dict[str, Any]]], args: argparse.Namespace) -> None:
    from rich.console import Console
    from rich.table import Table

    local, ray = summary(rows["local"], args.runs), summary(rows["ray"], args.runs)
    same = all(r["outcomes"] == rows["local"][0]["outcomes"] for r in rows["local"] + rows["ray"])
    table = Table(
        title=f"{args.runs} composed runs of {args.scenario}, no recording, medians of "
        f"{args.repeat}; 2 slots each (local: --jobs 2; Ray: 2 nodes × 1 CPU)"
    )
    for column in ("", "local (WarmPool)", "Ray (2 nodes)"):
        table.add_column(column, justify="right")
    rows_out = [
        ("throughput, runs/s", "runs_per_s", 1.0, "{:.2f}"),
        ("batch wall, s", "wall_s", 1.0, "{:.2f}"),
        ("opening the pool, s", "open_s", 1.0, "{:.2f}"),
        ("per-run cost (in its worker), s", "run_s", 1.0, "{:.3f}"),
        ("per-task overhead (waited − run), ms", "task_overhead_s", 1000.0, "{:.1f}"),
        ("CPU per run, every process involved, s", "cpu_per_run_s", 1.0, "{:.3f}"),
        ("driver CPU per run, ms", "driver_cpu_per_run_s", 1000.0, "{:.2f}"),
        ("empty Ray task, one at a time, ms", "empty_task_round_trip_s", 1000.0, "{:.2f}"),
        ("empty Ray task, 200 at once, ms each", "empty_task_at_once_s", 1000.0, "{:.2f}"),
        ("idle cluster (2 nodes), % of a core", "idle_cores", 100.0, "{:.1f}"),
    ]
    for label, key, scale, fmt in rows_out:
        cells = [fmt.format(s[key] * scale) if key in s else "–" for s in (local, ray)]
        table.add_row(label, *cells)
    Console(highlight=False).print(table)
    overhead = (local["runs_per_s"] / ray["runs_per_s"] - 1.0) * 100.0
    cpu_overhead = (ray["cpu_per_run_s"] / local["cpu_per_run_s"] - 1.0) * 100.0
    print(f"Ray overhead on one machine, CPU per run: {cpu_overhead:+.1f} %")
    print(f"Ray overhead on one machine, batch wall time: {overhead:+.1f} %")
    print(f"same outcomes (ticks, mean deviation) per seed in every batch: {same}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--scenario", default="paper_static")
    parser.add_argument("--drive", metavar="POOL_ARGV_JSON", help=argparse.SUPPRESS)
    parser.add_argument("--namespaces", default="", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.drive is not None:
        namespaces = [n for n in args.namespaces.split(",") if n]
        print(json.dumps(drive(json.loads(args.drive), args.scenario, args.runs, namespaces)))
        return 0
    report(measure(args), args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
