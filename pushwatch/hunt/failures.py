"""A kept failure: ``DIR/failures/<id>/`` with everything needed to see it again.

``<id>`` is the case's index and the invariant it broke (``00017-drove_without_box``). In it:

* ``plan.toml`` — the minimal fault plan (the shrunk one; ``original_plan.toml`` as drawn),
* ``world.toml`` — the drawn world as a scenario, when the hunt drew worlds,
* ``summary.json`` — seed, invariant, every violation and the report of the minimal case,
  how it was shrunk (each step), whether a second run recorded the same payloads,
* ``recording.mcap`` — the minimal case's recording (open it with `pushwatch analyze`),
* ``repro.sh`` — runs the minimal case again (the one `pushwatch run` line, recording to
  ``repro.mcap``) and checks (``python -m pushwatch.hunt.verify``) that the invariant fails
  again and that every recorded payload is the same as in ``recording.mcap``.
"""

from __future__ import annotations

import json
import os
import shlex
import sys
from pathlib import Path
from typing import Any

import msgspec

from pushwatch.faults.writer import dumps
from pushwatch.hunt.draw import Case
from pushwatch.hunt.running import PLAN, WORLD, CaseRunner, Ran
from pushwatch.hunt.shrink import Shrunk
from pushwatch.hunt.space import Invariants
from pushwatch.nodes.test_only import WEAKEN_ENV

SUMMARY = "summary.json"
RECORDING = "recording.mcap"
REPRO = "repro.sh"


def failure_id(index: int, invariant: str) -> str:
    return f"{index:05d}-{invariant}"


def write_failure(
    folder: Path,
    runner: CaseRunner,
    original: Case,
    invariant: str,
    shrunk: Shrunk | None,
    meta: dict[str, Any],
    weakened: frozenset[str],
) -> dict[str, Any]:
    """Runs the minimal case once more, recorded, and once again to check it repeats; writes
    the folder; returns its summary."""
    case = shrunk.case if shrunk is not None else original
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "original_plan.toml").write_text(dumps(original.plan, comment="as drawn"))
    recording = folder / RECORDING
    ran = runner.run(case, folder, recording)  # writes plan.toml (and world.toml) here
    _again, difference = runner.reproduces(case, folder, recording)
    summary = {
        "id": folder.name,
        "index": original.index,
        "invariant": invariant,
        "still_fails": invariant in {v.name for v in ran.violations},
        "seed": case.seed,
        "scenario": runner.scenario if case.world is None else WORLD,
        "violations": [{"name": v.name, "detail": v.detail} for v in ran.violations],
        "deterministic_reproduction": difference is None,
        "difference": None if difference is None else difference.detail,
        "shrink": None
        if shrunk is None
        else {"steps": list(shrunk.steps), "runs": shrunk.tried, "local_minimum": shrunk.minimal},
        "rules_drawn": len(original.plan.rules),
        "rules_left": len(case.plan.rules),
        "limits": msgspec.to_builtins(runner.limits),
        "weakened": sorted(weakened),
        "hunt": meta,
        "report": msgspec.to_builtins(ran.report),
        "stderr_tail": ran.stderr_tail,
        "case": msgspec.to_builtins(case),
    }
    (folder / SUMMARY).write_text(json.dumps(summary, indent=2) + "\n")
    write_repro(folder, summary["scenario"], case, weakened)
    return summary


def repro_command(scenario: str, case: Case) -> list[str]:
    """The `pushwatch run` of the kept case, relative to its folder."""
    return [
        "run", scenario, f"--seed={case.seed}", f"--faults={PLAN}", "--placement=composed",
        "--record=repro.mcap", "--run-id=repro", "--no-progress", "--json",
    ]  # fmt: skip


def write_repro(folder: Path, scenario: str, case: Case, weakened: frozenset[str]) -> Path:
    if scenario != WORLD and Path(scenario).exists():
        scenario = str(Path(scenario).resolve())
    run = " ".join(shlex.quote(a) for a in repro_command(scenario, case))
    env = f"export {WEAKEN_ENV}={','.join(sorted(weakened))}  # the hunt ran a weakened team\n"
    # The same code as the hunt's: an interpreter (and a source tree the hunt ran from).
    path = os.environ.get("PYTHONPATH")
    code = f'export PYTHONPATH="${{PYTHONPATH:-{path}}}"\n' if path else ""
    text = (
        "#!/bin/sh\n"
        f"# pushwatch hunt: {folder.name}. Runs the minimal case again, recording repro.mcap,\n"
        "# then checks that the same invariant fails and every payload equals recording.mcap.\n"
        "set -u\n"
        'cd "$(dirname "$0")"\n'
        f'PYTHON="${{PYTHON:-{shlex.quote(sys.executable)}}}"\n'
        + code
        + (env if weakened else "")
        + f'"$PYTHON" -m pushwatch {run} > repro.json\n'
        + '"$PYTHON" -m pushwatch.hunt.verify .\n'
    )
    script = folder / REPRO
    script.write_text(text)
    script.chmod(0o755)
    return script


def limits_of(summary: dict[str, Any]) -> Invariants:
    return msgspec.convert(summary["limits"], Invariants)


def ran_violations(ran: Ran) -> set[str]:
    return {v.name for v in ran.violations}
