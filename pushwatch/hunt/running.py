"""Running a case on the pool: its files, its RunSpec, its violations; the determinism check.

A case's plan (and drawn world) are written as files the run reads, exactly what `pushwatch
run` would be given by hand, and the run goes to the campaign pool (launch/workers.py: warm
workers, or whatever pool the options chose) as a RunSpec, like the sweep's.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import msgspec

from bus_schemas.scenario import Scenario
from pushwatch.faults.writer import dumps
from pushwatch.hunt.draw import Case, scenario_with
from pushwatch.hunt.invariants import Violation, not_reproduced, violations
from pushwatch.hunt.space import Invariants
from pushwatch.hunt.worldfile import scenario_toml
from pushwatch.launch.report import ReportError, RunReport, last_report
from pushwatch.launch.spec import RunSpec
from pushwatch.launch.sweep import run_spec
from pushwatch.launch.workers import Pool

PLAN = "plan.toml"
WORLD = "world.toml"
STDERR_LINES = 8


@dataclass(frozen=True)
class Ran:
    returncode: int | None
    report: RunReport | None
    error: str | None
    violations: list[Violation]
    wall_s: float
    stderr_tail: str = ""  # the run's last lines on stderr: why a process ended, say


@dataclass(frozen=True)
class CaseRunner:
    pool: Pool
    scenario: str  # as the user gave it: a shipped name or a file
    base: Scenario
    limits: Invariants

    def write(self, case: Case, folder: Path) -> str:
        """The case's files in ``folder``; the scenario argument of its run."""
        folder.mkdir(parents=True, exist_ok=True)
        (folder / PLAN).write_text(dumps(case.plan, comment=f"pushwatch hunt: case {case.index}"))
        if case.world is None:
            return self.scenario
        name = f"{self.base.name}-hunt{case.index}"[:64]
        world = scenario_with(self.base, case.world, name)
        (folder / WORLD).write_text(
            scenario_toml(world, comment=f"pushwatch hunt: case {case.index}")
        )
        return str(folder / WORLD)

    def spec(self, case: Case, folder: Path, record: Path | None = None) -> RunSpec:
        scenario = self.write(case, folder)
        spec = run_spec(scenario, case.seed, folder / PLAN)
        if record is not None:
            spec = msgspec.structs.replace(spec, record=True, recording_path=str(record))
        return spec

    def run(self, case: Case, folder: Path, record: Path | None = None) -> Ran:
        code, out, err, wall = self.pool.run(self.spec(case, folder, record))
        report, error = None, None
        try:
            report = last_report(out)
        except ReportError:
            tail = err.strip().splitlines()[-1:] or ["no output"]
            error = f"exit {code}: {tail[0][:300]}"
        last_lines = "\n".join(err.strip().splitlines()[-STDERR_LINES:])
        return Ran(code, report, error, violations(report, error, self.limits), wall, last_lines)

    def reproduces(self, case: Case, folder: Path, first: Path) -> tuple[Ran, Violation | None]:
        """The case run again, recorded beside ``first`` (a recording of it): the run, and a
        violation if the two recorded different payloads."""
        second = folder / "again.mcap"
        ran = self.run(case, folder, second)
        try:
            return ran, payload_difference(first, second)
        finally:
            second.unlink(missing_ok=True)

    def determinism_check(self, case: Case, folder: Path) -> Violation | None:
        """Two recorded runs of the case; a violation unless their payloads are the same."""
        folder.mkdir(parents=True, exist_ok=True)
        try:
            self.run(case, folder, folder / "first.mcap")
            return self.reproduces(case, folder, folder / "first.mcap")[1]
        finally:
            shutil.rmtree(folder, ignore_errors=True)


def payloads_by_key(path: Path) -> dict[str, list[bytes]]:
    """Every key's payloads in a recording, relative to the run's prefix (pushwatch/<run-id>/),
    so that two runs with different run ids compare."""
    from pushwatch.recording.mcap_reader import iter_messages

    found: dict[str, list[bytes]] = {}
    for msg in iter_messages(path):
        parts = msg.topic.split("/", 2)
        if len(parts) == 3 and parts[0] == "pushwatch":
            found.setdefault(parts[2], []).append(msg.payload)
    return found


def payload_difference(a: Path, b: Path) -> Violation | None:
    if not a.exists() or not b.exists():
        return not_reproduced(f"no recording to compare ({a.name} or {b.name} missing)")
    first, second = payloads_by_key(a), payloads_by_key(b)
    keys = sorted(k for k in first.keys() | second.keys() if first.get(k) != second.get(k))
    if not keys:
        return None
    return not_reproduced(f"a second run recorded other payloads on {', '.join(keys[:5])}")
