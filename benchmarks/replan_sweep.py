"""The avoidance sweep of issue 12: every shipped scenario and the gap / disc worlds, seeds,
noise on and off, through the one-process harness (tests/harness/closed_loop.py), with the
same sweep of a baseline revision (default: main) beside it, in the same run.

Per scenario × noise, over the seeds:

    delivered n/N · worst mean deviation · min box clearance (ground truth) · collisions ·
    wheel-limit violations · mode switches (worst) · tracking-turn reversals on straight
    stretches (worst: a tracking turn the other way than the tracking turn before it, with
    only tracking modes between) · longest hold of one moving mode [s] · longest time the
    box got no 0.25 m nearer to the truck [s] (detours count: it is a symptom, not a bound)

The baseline runs in a temporary ``git worktree`` of the revision, in a child interpreter whose
PYTHONPATH is that tree; the worlds built in code (tests/harness/worlds.py) are loaded into it
by path, so the baseline needs nothing of this branch but that file. Without noise and without
disturbances a world is the same for every seed: it runs once (seed 1).

    .venv/bin/python -m benchmarks.replan_sweep                      # all, seeds 1-10, vs main
    .venv/bin/python -m benchmarks.replan_sweep --seeds 1-3 --only gap_2.4,paper_static
    .venv/bin/python -m benchmarks.replan_sweep --baseline none      # this tree only
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from types import ModuleType
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PROGRESS_M = 0.25  # the box nearer the truck by this much counts as progress (the column)
MOVING = {
    "track_forward", "track_turn_l", "track_turn_r", "avoid_approach", "avoid_turn_l",
    "avoid_turn_r", "avoid_pass",
}  # fmt: skip


def _worlds_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("_sweep_worlds", ROOT / "tests/harness/worlds.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def worlds() -> dict[str, Any]:
    """Every world of the sweep by name: the shipped scenarios, then the built ones."""
    from bus_schemas.scenario import load, one_team_names

    built = _worlds_module()
    found: dict[str, Any] = {name: load(name) for name in one_team_names()}
    for width in (2.0, 2.2, 2.4, 2.8):
        sc = built.gap_scenario(width)
        found[sc.name] = sc
    for sc in (built.gap_scenario(2.4, offset_m=0.4), built.disc_scenario(1.0, offset_m=1.3)):
        found[sc.name] = sc
    return found


def _reversals(modes: list[str]) -> int:
    count, last_turn = 0, ""
    for mode in modes:
        if mode in ("track_turn_l", "track_turn_r"):
            if last_turn and mode != last_turn:
                count += 1
            last_turn = mode
        elif mode != "track_forward":
            last_turn = ""
    return count


def _longest_hold_s(modes: list[str], dt_s: float) -> float:
    best = run = 0
    for k, mode in enumerate(modes):
        run = run + 1 if k and mode == modes[k - 1] else 1
        if mode in MOVING:
            best = max(best, run)
    return best * dt_s


def _longest_no_progress_s(distances: list[float], dt_s: float) -> float:
    best, mark, since = 0, math.inf, 0
    for k, d in enumerate(distances):
        if d <= mark - PROGRESS_M or k == 0:
            mark, since = d, k
        best = max(best, k - since)
    return best * dt_s


def one_run(sc: Any, seed: int, noisy: bool) -> dict[str, Any]:
    from tests.harness.closed_loop import MODERATE_NOISE, run

    distances: list[float] = []

    def on_tick(world: Any) -> None:
        distances.append(world.distance_to_goal_m())

    r = run(sc, seed, noise=MODERATE_NOISE if noisy else None, keep_trace=True, on_tick=on_tick)
    modes = [mode for _, mode, _ in r.trace]
    dt_s = 1.0 / sc.sim.control_hz
    return {
        "success": r.success,
        "time_s": r.sim_time_s,
        "mean_dev_m": r.mean_deviation_m,
        "clearance_m": r.min_box_clearance_m,
        "collisions": r.obstacle_collisions,
        "violations": r.wheel_limit_violations + r.strategy_eq5_violations,
        "switches": r.mode_switches,
        "reversals": _reversals(modes),
        "hold_s": _longest_hold_s(modes, dt_s),
        "no_progress_s": _longest_no_progress_s(distances, dt_s),
        "last_mode": modes[-1] if modes else "",
    }


def sweep(names: list[str], seeds: list[int]) -> dict[str, list[dict[str, Any]]]:
    found = worlds()
    rows: dict[str, list[dict[str, Any]]] = {}
    for name in names:
        sc = found[name]
        for noisy in (False, True):
            runs = seeds if noisy or sc.disturbed else seeds[:1]
            key = f"{name}|{'noise' if noisy else 'clean'}"
            rows[key] = [one_run(sc, seed, noisy) | {"seed": seed} for seed in runs]
            print(f"  {key}: done", file=sys.stderr, flush=True)
    return rows


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def _baseline(rev: str, names: list[str], seeds: str) -> dict[str, list[dict[str, Any]]]:
    with tempfile.TemporaryDirectory(prefix="replan-base-") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), rev],
            check=True, capture_output=True,
        )  # fmt: skip
        try:
            env = os.environ | {"PYTHONPATH": str(tree)}
            out = subprocess.run(
                [sys.executable, str(Path(__file__).resolve()), "--worker", "--seeds", seeds,
                 "--only", ",".join(names)],
                check=True, env=env, cwd=str(tree), stdout=subprocess.PIPE, text=True,
            )  # fmt: skip
            result: dict[str, list[dict[str, Any]]] = json.loads(out.stdout)
            return result
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                check=False, capture_output=True,
            )  # fmt: skip


def _cell(runs: list[dict[str, Any]]) -> str:
    ok = sum(r["success"] for r in runs)
    clearance = min(r["clearance_m"] for r in runs)
    clr = "  -  " if math.isinf(clearance) else f"{clearance:5.3f}"
    return (
        f"{ok:2d}/{len(runs):<2d} {max(r['mean_dev_m'] for r in runs) * 1000:5.1f} {clr} "
        f"{sum(r['collisions'] for r in runs):3d} {sum(r['violations'] for r in runs):2d} "
        f"{max(r['switches'] for r in runs):4d} {max(r['reversals'] for r in runs):3d} "
        f"{max(r['hold_s'] for r in runs):6.1f} {max(r['no_progress_s'] for r in runs):6.1f}"
    )


CELL_HEAD = "ok    dev  clear col vi  sw  rev  hold_s nopr_s"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="1-10", help="a range, e.g. 1-10")
    parser.add_argument("--only", default="", help="comma-separated world names")
    parser.add_argument("--baseline", default="main", help="a git revision, or none")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", default="", help="write both sweeps as JSON here")
    args = parser.parse_args(argv)
    sys.path.insert(0, os.environ.get("PYTHONPATH", "").split(os.pathsep)[0] or str(ROOT))
    names = [n for n in args.only.split(",") if n] or list(worlds())
    seeds = _seeds(args.seeds)
    if args.worker:
        print(json.dumps(sweep(names, seeds)))
        return 0
    base = None if args.baseline == "none" else _baseline(args.baseline, names, args.seeds)
    mine = sweep(names, seeds)
    if args.out:
        Path(args.out).write_text(json.dumps({"baseline": base, "this": mine}, indent=1))
    width = max(len(k) for k in mine)
    print(f"{'world|noise':<{width}}  {'this tree: ' + CELL_HEAD}" +
          ("" if base is None else f"   | {args.baseline}: {CELL_HEAD}"))  # fmt: skip
    for key, runs in mine.items():
        line = f"{key:<{width}}  {'':11}{_cell(runs)}"
        if base is not None and key in base:
            line += f"   | {'':{len(args.baseline) + 2}}{_cell(base[key])}"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
