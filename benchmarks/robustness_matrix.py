"""The robustness matrix: every shipped scenario × seeds × perception loss × each disturbance.

Each disturbance is applied at its documented level, the one of the shipped scenario that
carries it (``DISTURBANCES``): its table replaces the same table of the scenario under test, so
``floor`` puts paper_static_rough's regions into every world, ``box`` paper_static_heavy's draws,
``push`` paper_static_pushed's pushes, ``wheels`` paper_static_slip's wheel noise; ``none``
runs the scenario as shipped. Perception loss is a drop rule on ``agent/watcher/perception`` at
each pusher (as ``pushwatch sweep``'s). Every run is lockstep, composed, on warm workers
(pushwatch/launch/workers.py), without a recorder; one row per (scenario, disturbance, loss):

    delivered n/N, worst mean deviation, worst max deviation, min clearance (when the run
    report carries ``min_clearance_m``), collisions and wheel-limit violations (summed).

    .venv/bin/python -m benchmarks.robustness_matrix                       # the full grid
    .venv/bin/python -m benchmarks.robustness_matrix --scenarios paper_static,paper_dynamic \\
        --seeds 1-2 --loss 0,0.4 --disturbances none,push --jobs 2 --out runs/matrix.json

The full grid (13 scenarios × 10 seeds × 2 losses × 5 disturbances = 1300 runs of 45-60 s
simulated) takes hours on two shared cores; the targets are in the README (issue 12).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import msgspec

from bus_schemas.scenario import Scenario as ScenarioSpec
from bus_schemas.scenario import checked, load, one_team_names
from pushwatch.faults.writer import dumps, dumps_tables
from pushwatch.launch.report import ReportError, RunReport, last_report
from pushwatch.launch.spec import RunSpec
from pushwatch.launch.sweep import Cell, cell_plan
from pushwatch.launch.workers import WarmPool

# disturbance → (the shipped scenario that documents its level, the table path it replaces)
DISTURBANCES: dict[str, tuple[str, tuple[str, ...]]] = {
    "floor": ("paper_static_rough", ("floor",)),
    "box": ("paper_static_heavy", ("disturbances", "box")),
    "push": ("paper_static_pushed", ("disturbances", "push")),
    "wheels": ("paper_static_slip", ("disturbances", "wheels")),
}
PERCEPTION = ("agent/watcher/perception",)


@dataclass(frozen=True)
class Run:
    scenario: str
    disturbance: str
    loss: float
    seed: int


@dataclass
class Outcome:
    run: Run
    success: bool
    reason: str
    mean_deviation_m: float | None
    max_deviation_m: float | None
    min_clearance_m: float | None
    obstacle_collisions: int
    wheel_limit_violations: int
    wall_s: float


# ---- the worlds and plans


def _table(data: dict[str, Any], path: tuple[str, ...]) -> Any:
    for name in path:
        data = data[name]
    return data


def _put(data: dict[str, Any], path: tuple[str, ...], value: Any) -> None:
    for name in path[:-1]:
        data = data.setdefault(name, {})
    data[path[-1]] = value


def disturbed(scenario: str, disturbance: str) -> dict[str, Any]:
    """The scenario's tables with the disturbance's table (at its documented level) in place."""
    tables: dict[str, Any] = msgspec.to_builtins(load(scenario))
    if disturbance != "none":
        source, path = DISTURBANCES[disturbance]
        _put(tables, path, _table(msgspec.to_builtins(load(source)), path))
    tables["name"] = f"{scenario}.{disturbance}"
    return tables


def write_worlds(
    scenarios: Sequence[str], disturbances: Sequence[str], folder: Path
) -> dict[tuple[str, str], Path]:
    """One scenario file per (scenario, disturbance), each checked as the launcher will."""
    paths: dict[tuple[str, str], Path] = {}
    for scenario in scenarios:
        for disturbance in disturbances:
            tables = disturbed(scenario, disturbance)
            checked(msgspec.convert(tables, ScenarioSpec), f"{scenario} + {disturbance}")
            path = folder / f"{tables['name']}.toml"
            comment = f"robustness matrix: {scenario} with the {disturbance} disturbance"
            path.write_text(dumps_tables(tables, comment=comment))
            paths[(scenario, disturbance)] = path
    return paths


def write_plans(losses: Sequence[float], folder: Path) -> dict[float, Path | None]:
    plans: dict[float, Path | None] = {}
    for loss in losses:
        if loss <= 0:
            plans[loss] = None
            continue
        path = folder / f"perception_loss_{loss:g}.toml"
        path.write_text(dumps(cell_plan(Cell(0, loss), PERCEPTION), comment="robustness matrix"))
        plans[loss] = path
    return plans


# ---- the runs


def outcome(run: Run, code: int | None, stdout: str, stderr: str, wall_s: float) -> Outcome:
    try:
        report: RunReport | None = last_report(stdout)
    except ReportError:
        report = None
    if report is None:
        why = (stderr.strip().splitlines() or [f"exit {code}, no report"])[-1]
        return Outcome(run, False, why, None, None, None, 0, 0, wall_s)
    clearance = getattr(report, "min_clearance_m", None)  # a later report may carry it
    return Outcome(
        run,
        report.success,
        report.reason,
        report.mean_deviation_m,
        report.max_deviation_m,
        clearance if isinstance(clearance, float) else None,
        report.obstacle_collisions,
        report.wheel_limit_violations,
        wall_s,
    )


def run_all(
    runs: Sequence[Run],
    worlds: dict[tuple[str, str], Path],
    plans: dict[float, Path | None],
    jobs: int,
) -> list[Outcome]:
    def one(pool: WarmPool, run: Run) -> Outcome:
        plan = plans[run.loss]
        spec = RunSpec(
            scenario=str(worlds[(run.scenario, run.disturbance)]),
            seed=run.seed,
            placement="composed",
            faults=None if plan is None else str(plan),
            record=False,
            progress=False,
            json_report=True,
        )
        code, out, err, wall_s = pool.run(spec)
        result = outcome(run, code, out, err, wall_s)
        mark = "ok" if result.success else "FAILED " + result.reason
        print(f"  {run.scenario}.{run.disturbance} loss {run.loss:g} seed {run.seed}: {mark}",
              file=sys.stderr, flush=True)  # fmt: skip
        return result

    with WarmPool(jobs) as pool, ThreadPoolExecutor(max_workers=jobs) as threads:
        return list(threads.map(lambda r: one(pool, r), runs))


# ---- the table


def _worst(values: Sequence[float | None], pick: Any) -> float | None:
    known = [v for v in values if v is not None]
    return pick(known) if known else None


def _mm(value: float | None) -> str:
    return "–" if value is None else f"{value * 1000:.1f}"


def table(outcomes: Sequence[Outcome]) -> str:
    groups: dict[tuple[str, str, float], list[Outcome]] = {}
    for o in outcomes:
        groups.setdefault((o.run.scenario, o.run.disturbance, o.run.loss), []).append(o)
    head = (
        f"{'scenario':<24} {'disturbance':<11} {'loss':>5} {'delivered':>9} "
        f"{'worst mean dev mm':>17} {'worst max dev mm':>16} {'min clear m':>11} "
        f"{'coll':>4} {'viol':>4}"
    )
    lines = [head, "-" * len(head)]
    for (scenario, disturbance, loss), group in groups.items():
        delivered = sum(o.success for o in group)
        clearance = _worst([o.min_clearance_m for o in group], min)
        lines.append(
            f"{scenario:<24} {disturbance:<11} {loss:>5.0%} {delivered:>4}/{len(group):<4} "
            f"{_mm(_worst([o.mean_deviation_m for o in group], max)):>17} "
            f"{_mm(_worst([o.max_deviation_m for o in group], max)):>16} "
            f"{'–' if clearance is None else f'{clearance:.3f}':>11} "
            f"{sum(o.obstacle_collisions for o in group):>4} "
            f"{sum(o.wheel_limit_violations for o in group):>4}"
        )
    return "\n".join(lines)


# ---- the command line


def _seeds(text: str) -> list[int]:
    """``1-10`` or ``1,3,5``."""
    if "-" in text:
        low, high = (int(part) for part in text.split("-", 1))
        return list(range(low, high + 1))
    return [int(part) for part in text.split(",")]


def _names(text: str, known: Sequence[str], what: str) -> list[str]:
    names = [name for name in text.split(",") if name]
    unknown = [name for name in names if name not in known]
    if unknown:
        raise argparse.ArgumentTypeError(
            f"unknown {what} {', '.join(unknown)}; known: {', '.join(known)}"
        )
    return names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    shipped = one_team_names()  # disturbances act on one team's box and robots
    kinds = ["none", *DISTURBANCES]
    parser.add_argument("--scenarios", default=",".join(shipped))
    parser.add_argument("--disturbances", default=",".join(kinds))
    parser.add_argument("--seeds", type=_seeds, default=_seeds("1-10"))
    parser.add_argument("--loss", default="0,0.4", help="perception loss probabilities")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, help="write every run's outcome here (JSON)")
    args = parser.parse_args(argv)
    try:
        scenarios = _names(args.scenarios, shipped, "scenario")
        disturbances = _names(args.disturbances, kinds, "disturbance")
    except argparse.ArgumentTypeError as err:
        parser.error(str(err))
    losses = [float(p) for p in args.loss.split(",")]
    runs = [
        Run(s, d, loss, seed)
        for s in scenarios
        for d in disturbances
        for loss in losses
        for seed in args.seeds
    ]
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="pushwatch-matrix-") as tmp:
        folder = Path(tmp)
        worlds = write_worlds(scenarios, disturbances, folder)
        plans = write_plans(losses, folder)
        print(f"{len(runs)} runs on {args.jobs} warm workers", file=sys.stderr, flush=True)
        outcomes = run_all(runs, worlds, plans, args.jobs)
    print(table(outcomes))
    print(f"\n{len(runs)} runs in {time.monotonic() - started:.0f} s wall")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps([asdict(o) for o in outcomes], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
