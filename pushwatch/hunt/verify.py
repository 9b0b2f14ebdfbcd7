"""`python -m pushwatch.hunt.verify FAILURE_DIR`: did repro.sh reproduce the kept failure?

Reads the run's report (``repro.json``, the last line `pushwatch run --json` printed) and
recording (``repro.mcap``) that repro.sh just made, and says whether the failure's invariant
fails again and whether every recorded payload equals the kept ``recording.mcap``. Exit 0 when
both hold, 1 when not, 2 when the folder is not a kept failure.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pushwatch.hunt.failures import RECORDING, SUMMARY, limits_of
from pushwatch.hunt.invariants import violations
from pushwatch.hunt.running import payload_difference
from pushwatch.launch.report import ReportError, last_report


def verify(folder: Path) -> tuple[int, str]:
    try:
        summary = json.loads((folder / SUMMARY).read_text())
    except (OSError, ValueError) as err:
        return 2, f"{folder}: not a kept failure ({err})"
    invariant = summary["invariant"]
    try:
        report = last_report((folder / "repro.json").read_text())
    except (OSError, ReportError) as err:
        return 1, f"{folder.name}: the run gave no report ({err})"
    names = {v.name for v in violations(report, None, limits_of(summary))}
    difference = payload_difference(folder / RECORDING, folder / "repro.mcap")
    same = "every payload as recorded" if difference is None else difference.detail
    if invariant in names and difference is None:
        return 0, f"{folder.name}: reproduced: {invariant} fails again, {same}"
    fails = f"{invariant} fails again" if invariant in names else f"{invariant} holds now"
    return 1, f"{folder.name}: NOT reproduced: {fails}; {same}"


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m pushwatch.hunt.verify FAILURE_DIR", file=sys.stderr)
        return 2
    code, line = verify(Path(argv[0]).resolve())
    print(line, file=sys.stderr if code else sys.stdout)
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
