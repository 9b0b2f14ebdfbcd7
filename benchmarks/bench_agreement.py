"""Agreement under loss: deviation and the pushers' longest mode disagreement per perception loss.

Each run is `pushwatch run SCENARIO --placement composed` (lockstep, recorded) with a drop rule
on ``agent/watcher/perception`` at each pusher (a draw per link, as the shipped
``perception_loss_*`` plans), optionally a drop rule on the pushers' states (``--state-loss``).
From the recording: mean / max deviation (the run's report), the longest run of consecutive
ticks in which the two pushers' AgentState modes differ, how many ticks differ, and how many
ticks apart they first left STOP. ``--baseline TREE`` runs the same grid with another checkout
(e.g. a temporary `git worktree add /tmp/main-tree main`) in the same run, side by side:

    .venv/bin/python -m benchmarks.bench_agreement --baseline /tmp/main-tree
    .venv/bin/python -m benchmarks.bench_agreement --scenarios paper_dynamic --seeds 9 \\
        --loss 0.4 --state-loss 0.1

Both trees' recordings are read with this tree's analysis (the MCAP and AgentState formats are
the same; older states decode with the new fields' defaults).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pushwatch.analysis.agreement import Agreement, recorded_agreement  # noqa: E402
from pushwatch.launch.report import ReportError, RunReport, last_report  # noqa: E402


@dataclass(frozen=True)
class Cell:
    scenario: str
    loss: float
    seed: int


@dataclass(frozen=True)
class Outcome:
    report: RunReport | None
    agreement: Agreement | None
    error: str = ""


def plan_text(loss: float, state_loss: float) -> str:
    rules = []
    if loss > 0.0:
        rules.append(
            '[[rule]]\nname = "perception_loss"\nkeys = ["agent/watcher/perception"]\n'
            f"drop = {{ probability = {loss} }}\n"
        )
    if state_loss > 0.0:
        rules.append(
            '[[rule]]\nname = "state_loss"\nkeys = ["agent/pusher_l/state", '
            '"agent/pusher_r/state"]\nreceivers = ["pusher_l", "pusher_r"]\n'
            f"drop = {{ probability = {state_loss} }}\n"
        )
    return "\n".join(rules)


def one_run(tree: Path, cell: Cell, state_loss: float, work: Path, label: str) -> Outcome:
    name = f"{label}-{cell.scenario}-{cell.loss}-{cell.seed}"
    recording = work / f"{name}.mcap"
    argv = [
        sys.executable, "-m", "pushwatch", "run", cell.scenario, "--placement", "composed",
        "--seed", str(cell.seed), "--json", "--no-progress", "--record", str(recording),
    ]  # fmt: skip
    text = plan_text(cell.loss, state_loss)
    if text:
        plan = work / f"{name}.toml"
        plan.write_text(text)
        argv += ["--faults", str(plan)]
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(argv, cwd=tree, env=env, capture_output=True, text=True, timeout=600)
    try:
        report = last_report(done.stdout)
    except ReportError:
        return Outcome(None, None, done.stderr.strip().splitlines()[-1:][0][:80])
    found = recorded_agreement(recording, report.run_id) if recording.exists() else None
    recording.unlink(missing_ok=True)
    return Outcome(report, found)


def _mm(value: float | None) -> str:
    return "–" if value is None else f"{value * 1000:.1f}"


def row(label: str, cell: Cell, o: Outcome) -> str:
    if o.report is None or o.agreement is None:
        return f"| {cell.scenario} | {cell.loss:g} | {cell.seed} | {label} | error: {o.error} |"
    r, a = o.report, o.agreement
    gap = "–" if a.start_gap_ticks is None else str(a.start_gap_ticks)
    ok = "yes" if r.success else "no"
    return (
        f"| {cell.scenario} | {cell.loss:g} | {cell.seed} | {label} | {ok} | "
        f"{_mm(r.mean_deviation_m)} | {_mm(r.max_deviation_m)} | {a.longest_apart_ticks} | "
        f"{a.ticks_apart} | {gap} |"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="paper_static,paper_dynamic")
    parser.add_argument("--loss", default="0,0.1,0.3,0.4,0.5")
    parser.add_argument("--seeds", default="0,9", help="comma-separated seeds")
    parser.add_argument("--state-loss", type=float, default=0.0, help="drop of pusher states")
    parser.add_argument("--baseline", type=Path, default=None, help="another checkout to compare")
    args = parser.parse_args(argv)
    trees = [("this", ROOT)] + ([("baseline", args.baseline.resolve())] if args.baseline else [])
    cells = [
        Cell(scenario, float(loss), int(seed))
        for scenario in args.scenarios.split(",")
        for loss in args.loss.split(",")
        for seed in args.seeds.split(",")
    ]
    print(
        "| scenario | loss | seed | tree | delivered | mean dev [mm] | max dev [mm] | "
        "longest disagreement [ticks] | ticks apart | start gap [ticks] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="bench-agreement-") as tmp:
        for cell in cells:
            for label, tree in trees:  # alternating: both trees see the same machine load
                print(row(label, cell, one_run(tree, cell, args.state_loss, Path(tmp), label)))
                sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
