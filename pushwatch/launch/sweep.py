"""`pushwatch sweep`: a scenario under a grid of message loss × delay, several seeds per cell.

Each cell (drop probability p, delay d ticks on the given keys) becomes a fault plan file; each
(cell, seed) is one ``pushwatch run SCENARIO --json --faults PLAN`` in a fresh interpreter, J at
a time, its command made from a RunSpec and its result read back as a RunReport. The reports
are gathered into a table per cell, a PNG (success rate and mean deviation against p, one line
per d) and a JSON file with every raw result.

The drop rule has the same name in every cell, so with one seed the messages lost at p are a
subset of those lost at any larger p (common random numbers): the curves compare like with like.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import msgspec
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from pushwatch.argtypes import positive_count
from pushwatch.faults.plan import Delay, Drop, FaultPlan, Rule
from pushwatch.faults.writer import dumps
from pushwatch.launch.report import ReportError, RunReport, last_report
from pushwatch.launch.spec import PLACEMENTS, Clock, Placement, RunSpec, command
from pushwatch.launch.workers import (
    Interrupted,
    Pool,
    add_pool_arguments,
    interrupts_abort,
    open_pool,
)
from pushwatch.terminal import human_console

DEFAULT_KEYS = ("agent/watcher/perception",)
RUN_TIMEOUT_S = 600.0
DROP_RULE = "sweep_drop"
DELAY_RULE = "sweep_delay"


# ---- the grid


@dataclass(frozen=True, order=True)
class Cell:
    delay_ticks: int  # first: cells sort by delay, then drop, as the plot's lines run
    drop: float

    @property
    def name(self) -> str:
        return f"drop{self.drop:g}_delay{self.delay_ticks}"


def grid(drops: Iterable[float], delays: Iterable[int]) -> list[Cell]:
    return sorted({Cell(d, p) for p in drops for d in delays})


def cell_plan(cell: Cell, keys: Sequence[str]) -> FaultPlan:
    rules: list[Rule] = []
    if cell.drop > 0:
        rules.append(Rule(name=DROP_RULE, keys=list(keys), drop=Drop(probability=cell.drop)))
    if cell.delay_ticks > 0:
        delay = Delay(ticks=cell.delay_ticks)
        rules.append(Rule(name=DELAY_RULE, keys=list(keys), delay=delay))
    description = f"sweep cell: drop p={cell.drop:g}, delay {cell.delay_ticks} ticks"
    return FaultPlan(description=description, rules=rules)


def write_plans(cells: Iterable[Cell], keys: Sequence[str], folder: Path) -> dict[Cell, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths: dict[Cell, Path] = {}
    for cell in cells:
        path = folder / f"{cell.name}.toml"
        path.write_text(dumps(cell_plan(cell, keys), comment="written by pushwatch sweep"))
        paths[cell] = path
    return paths


def run_spec(
    scenario: str,
    seed: int,
    plan: Path,
    *,
    clock: Clock = "lockstep",
    placement: Placement = "composed",
) -> RunSpec:
    """One run of the sweep: the cell's plan, no recorder, no display, the report as JSON."""
    return RunSpec(
        scenario=scenario,
        seed=seed,
        clock=clock,
        placement=placement,
        faults=str(plan),
        record=False,
        progress=False,
        json_report=True,
    )


def run_command(
    scenario: str,
    seed: int,
    plan: Path,
    *,
    clock: Clock = "lockstep",
    placement: Placement = "composed",
    python: str = sys.executable,
) -> list[str]:
    return command(run_spec(scenario, seed, plan, clock=clock, placement=placement), python=python)


# ---- one run


@dataclass(frozen=True)
class RunRecord:
    drop: float
    delay_ticks: int
    seed: int
    returncode: int | None
    summary: RunReport | None
    error: str | None
    wall_s: float

    @property
    def cell(self) -> Cell:
        return Cell(self.delay_ticks, self.drop)


def parse_summary(stdout: str) -> RunReport | None:
    """`pushwatch run --json` prints its report as the last line of stdout; None without one."""
    try:
        return last_report(stdout)
    except ReportError:
        return None


def record_of(
    cell: Cell, seed: int, returncode: int | None, stdout: str, stderr: str, wall_s: float
) -> RunRecord:
    summary, error = None, None
    try:
        summary = last_report(stdout)
    except ReportError as err:
        last = stdout.strip().splitlines()[-1:]
        if last and last[0].startswith("{"):  # a line meant as a report: say what is wrong
            error = f"exit {returncode}: {err}"[:300]
        else:
            tail = stderr.strip().splitlines()[-1:] or ["no output"]
            error = f"exit {returncode}: {tail[0][:300]}"
    return RunRecord(cell.drop, cell.delay_ticks, seed, returncode, summary, error, wall_s)


class Runner:
    """Runs commands as their own process groups, so a timeout or Ctrl-C kills whole runs."""

    def __init__(self, timeout_s: float = RUN_TIMEOUT_S) -> None:
        self.timeout_s = timeout_s
        self._live: set[subprocess.Popen[str]] = set()
        self._lock = threading.Lock()

    def run_spec(self, spec: RunSpec) -> tuple[int | None, str, str, float]:
        """`pushwatch run` of ``spec`` as a process of its own (its nodes are its children)."""
        return self.run(command(spec))

    def run(self, cmd: list[str]) -> tuple[int | None, str, str, float]:
        started = time.monotonic()
        proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        with self._lock:
            self._live.add(proc)
        try:
            out, err = proc.communicate(timeout=self.timeout_s)
            code: int | None = proc.returncode
        except subprocess.TimeoutExpired:
            self._kill(proc)
            out, err = proc.communicate()
            code, err = None, f"{err}\ntimed out after {self.timeout_s:g} s"
        finally:
            with self._lock:
                self._live.discard(proc)
        return code, out, err, time.monotonic() - started

    def kill_all(self) -> None:
        with self._lock:
            live = list(self._live)
        for proc in live:
            self._kill(proc)

    @staticmethod
    def _kill(proc: subprocess.Popen[str]) -> None:
        # Our own child's group (start_new_session): the launcher and everything it started.
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)


Job = tuple[Cell, int, RunSpec]
RunFn = Callable[[RunSpec], tuple[int | None, str, str, float]]


def run_all(
    jobs: list[Job], run: RunFn, workers: int, progress: Progress | None = None
) -> list[RunRecord]:
    """Every job, ``workers`` at a time; results in job order whatever order they finish in."""
    task = progress.add_task("sweep", total=len(jobs), last="") if progress else None
    records: dict[int, RunRecord] = {}
    pool = ThreadPoolExecutor(max_workers=max(1, workers))
    try:
        futures = {pool.submit(run, spec): i for i, (_, _, spec) in enumerate(jobs)}
        for future in as_completed(futures):
            i = futures[future]
            cell, seed, _ = jobs[i]
            records[i] = record_of(cell, seed, *future.result())
            if progress is not None and task is not None:
                progress.update(task, advance=1, last=f"{cell.name} seed {seed}")
    except BaseException:
        # Ctrl-C: queued runs never start, and the caller ends those in flight (kill_all, the
        # pool's close) instead of waiting here for them to finish, on a cluster possibly.
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return [records[i] for i in range(len(jobs))]


# ---- figures per cell


@dataclass(frozen=True)
class CellStats:
    drop: float
    delay_ticks: int
    runs: int
    successes: int
    success_rate: float | None
    mean_deviation_m: float | None  # over every run with a summary, failed ones too
    mean_time_to_goal_s: float | None  # over the successful runs
    collisions: int
    wheel_limit_violations: int
    errors: int  # runs without a summary (crash, timeout, bad input)


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def cell_stats(cell: Cell, records: list[RunRecord]) -> CellStats:
    summaries = [r.summary for r in records if r.summary is not None]
    wins = [s for s in summaries if s.success]
    deviations = [s.mean_deviation_m for s in summaries if s.mean_deviation_m is not None]
    times = [s.sim_time_s for s in wins]
    return CellStats(
        drop=cell.drop,
        delay_ticks=cell.delay_ticks,
        runs=len(records),
        successes=len(wins),
        success_rate=len(wins) / len(summaries) if summaries else None,
        mean_deviation_m=_mean(deviations),
        mean_time_to_goal_s=_mean(times),
        collisions=sum(s.obstacle_collisions for s in summaries),
        wheel_limit_violations=sum(s.wheel_limit_violations for s in summaries),
        errors=len(records) - len(summaries),
    )


def aggregate(records: Iterable[RunRecord]) -> list[CellStats]:
    by_cell: dict[Cell, list[RunRecord]] = {}
    for r in records:
        by_cell.setdefault(r.cell, []).append(r)
    return [cell_stats(cell, by_cell[cell]) for cell in sorted(by_cell)]


def _fmt(value: float | None, scale: float = 1.0, digits: int = 2) -> str:
    return "–" if value is None else f"{value * scale:.{digits}f}"


def stats_table(stats: list[CellStats], title: str) -> Table:
    """One row per cell; narrow columns, so that it fits an 80-column terminal."""
    caption = (
        "ok: successful runs of those with a summary · dev: mean deviation (all runs) · "
        "goal: mean sim time to the goal (successful runs) · coll, wheel: obstacle collisions, "
        "wheel-limit violations (totals) · err: runs without a summary"
    )
    table = Table(title=title, caption=caption)
    for name in ("drop", "delay", "runs", "ok", "rate", "dev mm", "goal s", "coll", "wheel", "err"):
        table.add_column(name, justify="right")
    for s in stats:
        table.add_row(
            f"{s.drop:g}",
            str(s.delay_ticks),
            str(s.runs),
            f"{s.successes}/{s.runs - s.errors}",
            _fmt(s.success_rate, 100.0, 0) + ("" if s.success_rate is None else "%"),
            _fmt(s.mean_deviation_m, 1000.0, 1),
            _fmt(s.mean_time_to_goal_s, 1.0, 1),
            str(s.collisions),
            str(s.wheel_limit_violations),
            str(s.errors),
        )
    return table


def plot(stats: list[CellStats], path: Path, title: str) -> Path:
    """Success rate and mean deviation against drop probability, one line per delay."""
    from matplotlib.figure import Figure  # Agg through Figure.savefig: no pyplot, no display

    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax_ok, ax_dev = fig.subplots(1, 2)
    nan = float("nan")
    for delay in sorted({s.delay_ticks for s in stats}):
        line = sorted((s for s in stats if s.delay_ticks == delay), key=lambda s: s.drop)
        xs = [s.drop for s in line]
        label = f"delay {delay} ticks"
        rates = [nan if s.success_rate is None else s.success_rate for s in line]
        devs = [nan if s.mean_deviation_m is None else s.mean_deviation_m * 1000 for s in line]
        ax_ok.plot(xs, rates, marker="o", label=label)
        ax_dev.plot(xs, devs, marker="o", label=label)
    ax_ok.set(xlabel="drop probability", ylabel="success rate", ylim=(-0.05, 1.05))
    ax_dev.set(xlabel="drop probability", ylabel="mean deviation [mm]")
    for ax in (ax_ok, ax_dev):
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path


def results_document(
    meta: dict[str, Any], records: list[RunRecord], stats: list[CellStats]
) -> dict[str, Any]:
    # msgspec, not dataclasses.asdict: a record holds its RunReport, a Struct.
    runs: list[dict[str, Any]] = msgspec.to_builtins(records)
    return {**meta, "cells": [asdict(s) for s in stats], "runs": runs}


# ---- the command


def _floats(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected numbers like 0,0.1,0.2") from None
    if not values or not all(0.0 <= v <= 1.0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: probabilities between 0 and 1")
    return values


def _ints(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected whole ticks like 0,2,4") from None
    if not values or any(v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: ticks must be >= 0")
    return values


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario name (see `pushwatch scenarios`) or TOML file")
    parser.add_argument(
        "--drop", type=_floats, default=[0.0], metavar="P,P,...", help="drop probabilities"
    )
    parser.add_argument(
        "--delay", type=_ints, default=[0], metavar="D,D,...", help="delays in control ticks"
    )
    parser.add_argument(
        "--keys",
        action="append",
        metavar="KEYEXPR[,KEYEXPR]",
        help=f"keys to fault, relative to the run (repeatable; default {DEFAULT_KEYS[0]})",
    )
    parser.add_argument(
        "--seeds", type=positive_count, default=1, metavar="N", help="seeds per cell"
    )
    parser.add_argument("--first-seed", type=int, default=0, help="seeds run from here up")
    add_pool_arguments(parser)
    parser.add_argument("--out", metavar="DIR", help="default: runs/sweep-<scenario>-<time>/")
    parser.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument(
        "--placement",
        choices=PLACEMENTS,
        default="composed",
        help="composed (default): each run on a warm worker, every node in one process; "
        "processes: each run as `pushwatch run` with its own processes, to check against",
    )
    parser.add_argument(
        "--timeout", type=float, default=RUN_TIMEOUT_S, help="seconds per run before it is killed"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the cells as one JSON line last")


def keys_of(args: argparse.Namespace) -> list[str]:
    given = [k.strip() for arg in args.keys or [] for k in arg.split(",") if k.strip()]
    return given or list(DEFAULT_KEYS)


def out_dir(args: argparse.Namespace) -> Path:
    if args.out:
        return Path(args.out)
    return Path("runs") / f"sweep-{Path(args.scenario).stem}-{time.strftime('%Y%m%d-%H%M%S')}"


def _check_inputs(args: argparse.Namespace, keys: list[str]) -> str | None:
    """The scenario and the key expressions, checked before starting dozens of runs."""
    from bus_schemas.scenario import ScenarioError, load
    from pushwatch.faults.plan import FaultPlanError, loads

    try:
        load(args.scenario)
        probe = Rule(name=DROP_RULE, keys=keys, drop=Drop(probability=0.5))
        loads(dumps(FaultPlan(rules=[probe])), "--keys")
    except (ScenarioError, FaultPlanError) as err:
        return str(err)
    return None


def main(args: argparse.Namespace) -> int:
    keys = keys_of(args)
    problem = _check_inputs(args, keys)
    if problem is not None:
        print(f"pushwatch sweep: {problem}", file=sys.stderr)
        return 2
    if args.ray and args.placement != "composed":
        print("pushwatch sweep: --ray runs composed runs (drop --placement)", file=sys.stderr)
        return 2
    # Before any file is written: a cluster that cannot be reached is a one-line error (PoolError,
    # printed by the command line), not a folder of plans with no results.
    warm: Pool | None = open_pool(args) if args.placement == "composed" else None
    folder = out_dir(args)
    cells = grid(args.drop, args.delay)
    plans = write_plans(cells, keys, folder / "plans")
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    jobs: list[Job] = [
        (c, s, run_spec(args.scenario, s, plans[c], clock=args.clock, placement=args.placement))
        for c in cells
        for s in seeds
    ]
    runner = Runner(args.timeout)
    progress = Progress(
        TextColumn("[cyan]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        TextColumn("{task.fields[last]}"),
        console=Console(stderr=True),
        disable=args.no_progress,
    )
    aborts = [runner.kill_all] if warm is None else [warm.abort]
    try:
        # SIGTERM as Ctrl-C; either ends the runs in flight first (their threads then end
        # now), so that no process of the sweep is left when it returns.
        with interrupts_abort(*aborts), progress:
            records = run_all(
                jobs, runner.run_spec if warm is None else warm.run, args.jobs, progress
            )
    except KeyboardInterrupt as stop:
        runner.kill_all()
        print("pushwatch sweep: interrupted", file=sys.stderr)
        return stop.exit_code if isinstance(stop, Interrupted) else 130
    finally:
        if warm is not None:
            warm.close()
    return report(args, keys, folder, records)


def report(
    args: argparse.Namespace, keys: list[str], folder: Path, records: list[RunRecord]
) -> int:
    stats = aggregate(records)
    title = f"pushwatch sweep {Path(args.scenario).stem}: loss × delay on {', '.join(keys)}"
    human_console(json_on_stdout=args.json).print(stats_table(stats, title))
    png = plot(stats, folder / "sweep.png", title)
    meta = {
        "scenario": args.scenario,
        "keys": keys,
        "drops": args.drop,
        "delays_ticks": args.delay,
        "seeds": list(range(args.first_seed, args.first_seed + args.seeds)),
        "clock": args.clock,
        "pool": f"ray {args.ray}" if args.ray else "local",
        "figure": str(png),
    }
    results = folder / "results.json"
    results.write_text(json.dumps(results_document(meta, records, stats), indent=2) + "\n")
    print(f"results: {results}\nfigure:  {png}", file=sys.stderr)
    for bad in [r for r in records if r.error][:5]:
        print(
            f"  {Cell(bad.delay_ticks, bad.drop).name} seed {bad.seed}: {bad.error}",
            file=sys.stderr,
        )
    if args.json:
        print(json.dumps({**meta, "results": str(results), "cells": [asdict(s) for s in stats]}))
    # Failing the task is a measurement, not an error; a run without a summary is.
    return 1 if any(r.error for r in records) else 0


if __name__ == "__main__":  # until `pushwatch sweep` is wired into the CLI
    _parser = argparse.ArgumentParser(prog="pushwatch sweep", description=__doc__)
    add_arguments(_parser)
    sys.exit(main(_parser.parse_args()))
