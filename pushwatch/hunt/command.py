"""`pushwatch hunt SCENARIO --runs N | --time S`: random fault plans (and worlds), invariants,
shrinking, and every violation kept with the one command that reproduces it.

1. Case ``i`` is drawn from the space with the hunt's seed (draw.py: a pure function of seed
   and index) and run on the campaign pool (launch/workers.py), J at a time; its outcome is
   appended to ``DIR/results.jsonl`` as it finishes (store.py: a hunt started again resumes).
2. Determinism: every ``--check-every``-th passing case is run twice more, recorded, and the
   payloads compared; every kept failure is too (its minimal case, in step 3).
3. Each failing case is shrunk (shrink.py) while the *same* invariant fails, then kept in
   ``DIR/failures/<id>/`` (failures.py) with its recording and repro.sh.
4. The report: a table and ``DIR/report.png`` of outcomes by fault kind and intensity,
   ``DIR/report.json``; ``--json`` prints it as one line last.

Exit 0 when no case broke an invariant, 1 when some did (they are the findings), 2 on bad
input, 130 when interrupted (the hunt resumes from DIR).
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import shutil
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from bus_schemas.scenario import Scenario, ScenarioError
from bus_schemas.scenario import load as load_scenario
from pushwatch.argtypes import positive_count, positive_number
from pushwatch.hunt import report as hunt_report
from pushwatch.hunt.draw import Case, draw_case
from pushwatch.hunt.failures import SUMMARY, failure_id, write_failure
from pushwatch.hunt.invariants import DEADLINE_TRIPPED, first
from pushwatch.hunt.running import CaseRunner
from pushwatch.hunt.shrink import shrink
from pushwatch.hunt.space import SHIPPED, Space, SpaceError, for_scenario
from pushwatch.hunt.space import load as load_space
from pushwatch.hunt.store import Found, Outcome, Store, StoreError
from pushwatch.launch.workers import Interrupted, add_pool_arguments, interrupts_abort, open_pool
from pushwatch.nodes.test_only import WeakenError, disabled_failsafes

DEFAULT_SPACE = "survivable"
CHECK_EVERY = 20
SHRINK_BUDGET = 40
SHRINK_MAX = 20


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario name (see `pushwatch scenarios`) or TOML file")
    how_long = parser.add_mutually_exclusive_group(required=True)
    how_long.add_argument("--runs", type=positive_count, metavar="N", help="cases 0..N-1")
    how_long.add_argument(
        "--time", type=positive_number, metavar="S", help="draw cases for S seconds (then shrink)"
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="the hunt's seed: same seed ⇒ same cases"
    )
    parser.add_argument(
        "--space",
        default=DEFAULT_SPACE,
        metavar="SPACE",
        help=f"a shipped space ({', '.join(SHIPPED.names())}) or a TOML file "
        f"(default {DEFAULT_SPACE})",
    )
    parser.add_argument(
        "--worlds",
        action="store_true",
        help="draw each case's world too (the space's [worlds]) around SCENARIO's box and robots",
    )
    add_pool_arguments(parser)
    parser.add_argument("--out", required=True, metavar="DIR", help="results; again to resume")
    parser.add_argument(
        "--check-every",
        type=positive_count,
        default=CHECK_EVERY,
        metavar="M",
        help=f"run every M-th passing case twice more, recorded, to compare payloads "
        f"(default {CHECK_EVERY}; every kept failure is checked)",
    )
    parser.add_argument(
        "--shrink-budget", type=int, default=SHRINK_BUDGET, metavar="R",
        help=f"runs to shrink one failure with (default {SHRINK_BUDGET}; 0: keep as drawn)",
    )  # fmt: skip
    parser.add_argument(
        "--shrink-max", type=int, default=SHRINK_MAX, metavar="F",
        help=f"failures to shrink, gravest first (default {SHRINK_MAX}); the rest kept as drawn",
    )  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--json", action="store_true", help="print the report as one JSON line last"
    )


# ---- inputs


def _inputs(args: argparse.Namespace) -> tuple[Space, Scenario, frozenset[str]]:
    space = load_space(args.space)
    scenario = load_scenario(args.scenario)
    if scenario.teams:  # its fault plans and drawn worlds are one team's
        raise ScenarioError(
            f"{args.scenario}: a scenario of several teams (`$.teams`) cannot be hunted yet: "
            "fault plans and drawn worlds are built for one team"
        )
    if args.worlds and space.worlds is None:
        raise SpaceError(f"{args.space}: --worlds needs a [worlds] table in the space")
    space = for_scenario(space, scenario, args.space)  # @watcher, @pushers, ... as its team's
    return space, scenario, disabled_failsafes()


def hunt_meta(args: argparse.Namespace, weakened: frozenset[str]) -> dict[str, Any]:
    """What makes two hunts the same hunt (resuming needs the same cases)."""
    raw, _ = SHIPPED.read(args.space)
    scenario_text = _scenario_text(args.scenario)
    return {
        "scenario": args.scenario,
        "scenario_sha256": hashlib.sha256(scenario_text).hexdigest(),
        "space": args.space,
        "space_sha256": hashlib.sha256(raw).hexdigest(),
        "seed": args.seed,
        "worlds": bool(args.worlds),
        "weakened": sorted(weakened),
    }


def _scenario_text(name: str) -> bytes:
    from bus_schemas.scenario import SHIPPED as SCENARIOS

    return SCENARIOS.read(name)[0]


# ---- the hunt


class Hunt:
    def __init__(
        self, args: argparse.Namespace, space: Space, base: Scenario, weakened: frozenset[str]
    ) -> None:
        self.args = args
        self.space = space
        self.base = base
        self.weakened = weakened
        self.folder = Path(args.out)
        self.store = Store(self.folder)
        self.meta = hunt_meta(args, weakened)
        self.pool = open_pool(args)
        self.runner = CaseRunner(self.pool, args.scenario, base, space.invariants)
        self.stop = threading.Event()

    def case(self, index: int) -> Case:
        return draw_case(self.space, self.base, self.args.seed, index, worlds=self.args.worlds)

    def evaluate(self, index: int) -> Outcome:
        case = self.case(index)
        ran = self.runner.run(case, self.folder / "cases" / f"{index:05d}")
        found = list(ran.violations)
        checked = False
        if not found and (index + 1) % self.args.check_every == 0:  # cases M-1, 2M-1, ...
            checked = True
            difference = self.runner.determinism_check(case, self.folder / "checks" / str(index))
            if difference is not None:
                found.append(difference)
        outcome = Outcome(
            index=index, case=case, returncode=ran.returncode, report=ran.report,
            error=ran.error, violations=[Found(name=v.name, detail=v.detail) for v in found],
            determinism_checked=checked, wall_s=ran.wall_s,
            stderr_tail=ran.stderr_tail if found else "",
        )  # fmt: skip
        self.store.append(outcome)
        return outcome

    def indices(self, done: dict[int, Outcome]) -> Iterator[int]:
        counter = range(self.args.runs) if self.args.runs else itertools.count()
        return (i for i in counter if i not in done)

    def run_cases(self, done: dict[int, Outcome], progress: Progress) -> dict[int, Outcome]:
        total = self.args.runs
        task = progress.add_task("hunt", total=total, completed=len(done) if total else 0, last="")
        deadline = None if self.args.time is None else time.monotonic() + self.args.time
        results = dict(done)
        todo = self.indices(done)
        failed = sum(o.failed for o in done.values())
        with ThreadPoolExecutor(max_workers=self.args.jobs) as threads:
            running: set[Future[Outcome]] = set()
            while True:
                while len(running) < self.args.jobs and not self._over(deadline):
                    index = next(todo, None)
                    if index is None:
                        break
                    running.add(threads.submit(self.evaluate, index))
                if not running:
                    break
                finished, running = wait(running, return_when=FIRST_COMPLETED)
                for future in finished:
                    o = future.result()
                    results[o.index] = o
                    failed += o.failed
                    what = o.violations[0].name if o.violations else "ok"
                    progress.update(
                        task, advance=1, last=f"case {o.index}: {what} · {failed} failed"
                    )
        return results

    def _over(self, deadline: float | None) -> bool:
        return self.stop.is_set() or (deadline is not None and time.monotonic() >= deadline)

    def keep_failures(
        self, outcomes: dict[int, Outcome], progress: Progress
    ) -> list[dict[str, Any]]:
        failing = sorted(
            (o for o in outcomes.values() if o.failed),
            key=lambda o: (hunt_report_order(o), o.index),
        )
        task = progress.add_task("shrink", total=len(failing), last="")
        kept = []
        shrunk_so_far = 0
        for o in failing:
            invariant = first([_violation(v) for v in o.violations]) or "?"
            folder = self.folder / "failures" / failure_id(o.index, invariant)
            if (folder / SUMMARY).exists():  # kept before an interruption
                kept.append(json.loads((folder / SUMMARY).read_text()))
            else:
                shrunk = None
                if (
                    shrunk_so_far < self.args.shrink_max
                    and self.args.shrink_budget > 0
                    and shrinkable(o)
                ):
                    shrunk_so_far += 1  # those kept as drawn take no place
                    scratch = self.folder / "shrinking" / folder.name
                    shrunk = shrink(
                        o.case, self._still_fails(invariant, scratch),
                        budget=self.args.shrink_budget, batch=self.args.jobs,
                    )  # fmt: skip
                    shutil.rmtree(scratch, ignore_errors=True)
                kept.append(
                    write_failure(
                        folder, self.runner, o.case, invariant, shrunk, self.meta, self.weakened
                    )
                )
            progress.update(task, advance=1, last=folder.name)
        return kept

    def _still_fails(self, invariant: str, scratch: Path) -> Any:
        counter = itertools.count()

        def still_fails(cases: Sequence[Case]) -> list[bool]:
            folders = [scratch / str(next(counter)) for _ in cases]
            with ThreadPoolExecutor(max_workers=max(1, len(cases))) as threads:
                ran = list(threads.map(self.runner.run, cases, folders))
            return [invariant in {v.name for v in r.violations} for r in ran]

        return still_fails


def shrinkable(outcome: Outcome) -> bool:
    """Every failure but two runs recording different payloads: that one would need two
    recorded runs per candidate, and is kept as drawn. A tripped deadline is in one report."""
    v = outcome.violations[0]
    return v.name != "deterministic" or v.detail == DEADLINE_TRIPPED


def _violation(found: Found) -> Any:
    from pushwatch.hunt.invariants import Violation

    return Violation(found.name, found.detail)


def hunt_report_order(outcome: Outcome) -> int:
    from pushwatch.hunt.invariants import NAMES

    name = outcome.violations[0].name if outcome.violations else ""
    return NAMES.index(name) if name in NAMES else len(NAMES)


# ---- the command


def main(args: argparse.Namespace) -> int:
    try:
        space, base, weakened = _inputs(args)
    except (SpaceError, ScenarioError, WeakenError) as err:
        print(f"pushwatch hunt: {err}", file=sys.stderr)
        return 2
    hunt = Hunt(args, space, base, weakened)
    try:
        done = hunt.store.open(hunt.meta)
    except StoreError as err:
        hunt.pool.close()
        print(f"pushwatch hunt: {err}", file=sys.stderr)
        return 2
    progress = Progress(
        TextColumn("[cyan]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TimeElapsedColumn(), TextColumn("{task.fields[last]}"),
        console=Console(stderr=True), disable=args.no_progress,
    )  # fmt: skip
    started = time.monotonic()
    try:
        # SIGTERM as Ctrl-C; either kills the workers first, so that the case threads end now
        # (their runs raise) and no process of the hunt is left when it returns.
        with interrupts_abort(hunt.stop.set, hunt.pool.abort), progress:
            outcomes = hunt.run_cases(done, progress)
            hunting_s = time.monotonic() - started
            kept = hunt.keep_failures(outcomes, progress)
    except KeyboardInterrupt as stop:
        hunt.stop.set()
        print(
            f"pushwatch hunt: interrupted; run it again with --out {args.out} to resume",
            file=sys.stderr,
        )
        return stop.exit_code if isinstance(stop, Interrupted) else 130
    finally:
        hunt.pool.close()
    return finish(args, hunt, outcomes, kept, hunting_s, time.monotonic() - started)


def finish(
    args: argparse.Namespace,
    hunt: Hunt,
    outcomes: dict[int, Outcome],
    kept: list[dict[str, Any]],
    hunting_s: float,
    total_s: float,
) -> int:
    ordered = [outcomes[i] for i in sorted(outcomes)]
    worlds = " (drawn worlds)" if args.worlds else ""
    where = f"{Path(args.scenario).stem}{worlds}"
    title = f"pushwatch hunt {where}: space {Path(args.space).stem}, seed {args.seed}"
    rows = hunt_report.rows(ordered)
    Console(highlight=False).print(hunt_report.table(rows, title))
    png = hunt_report.plot(rows, hunt.folder / "report.png", title)
    walls = [o.wall_s for o in ordered]
    document = {
        **hunt.meta,
        "runs": len(ordered),
        "failed": sum(o.failed for o in ordered),
        "determinism_checked": sum(o.determinism_checked for o in ordered),
        "hunting_s": round(hunting_s, 2),
        "total_s": round(total_s, 2),
        "mean_run_wall_s": round(sum(walls) / len(walls), 3) if walls else None,
        "figure": str(png),
        "rows": [
            {
                "kind": r.kind,
                "intensity": r.bin,
                "cases": r.cases,
                "failed": r.failed,
                "invariants": r.invariants,
            }
            for r in rows
        ],
        "failures": [
            {
                k: s[k]
                for k in (
                    "id",
                    "invariant",
                    "still_fails",
                    "deterministic_reproduction",
                    "rules_drawn",
                    "rules_left",
                    "shrink",
                )
            }
            for s in kept
        ],
    }
    (hunt.folder / "report.json").write_text(json.dumps(document, indent=2) + "\n")
    print(f"report: {hunt.folder / 'report.json'}\nfigure: {png}", file=sys.stderr)
    for s in kept[:10]:
        detail = s["violations"][0]["detail"] if s["violations"] else s["invariant"]
        repro = hunt.folder / "failures" / s["id"] / "repro.sh"
        rules = f"{s['rules_left']} of {s['rules_drawn']} rules"
        print(f"  {s['id']}: {detail} ({rules}) -> {repro}", file=sys.stderr)
    if args.json:
        print(json.dumps(document))
    return 1 if document["failed"] else 0
