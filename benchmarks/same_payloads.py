"""Do two source trees record the same run? Payload for payload, key by key.

    python -m benchmarks.same_payloads /work/main . --scenario paper_static --scenario paper_dynamic
    python -m benchmarks.same_payloads /work/main . --scenario paper_static_spare \
        --faults spare_takes_pusher

Runs each scenario once per tree (lockstep, the same run id and seed, one after the other),
each tree's code taking precedence by PYTHONPATH in every child process, and compares the
recorded payloads of every key. Keys matching ``--ignore`` (default: the role auction's
``agent/*/role/*``, new with issue 14) are counted but not compared. Prints one line per
scenario and, where they differ, the first differing key and message; exit 1 if any differ.
"""

from __future__ import annotations

import argparse
import fnmatch
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from tests.integration.runs import recorded_payloads

ROLE_KEYS = "agent/*/role/*"


def record(
    tree: Path, scenario: str, run_id: str, path: Path, seed: int, faults: str | None = None
) -> None:
    env = {**os.environ, "PYTHONPATH": str(tree.resolve())}
    argv = [sys.executable, "-m", "pushwatch.cli", "run", scenario, "--run-id", run_id]
    argv += ["--seed", str(seed), "--record", str(path), "--json"]
    argv += [] if faults is None else ["--faults", faults]
    # From inside the tree: `python -m` puts the working directory before PYTHONPATH, so a
    # run started from the other tree (or this script's) would run that tree's code.
    done = subprocess.run(
        argv, env=env, cwd=tree, capture_output=True, text=True, timeout=600, check=False
    )
    if done.returncode != 0:
        raise SystemExit(f"{tree}: {scenario} exited {done.returncode}: {done.stderr[-2000:]}")


def compare(
    base: dict[str, list[bytes]], new: dict[str, list[bytes]], ignore: list[str]
) -> tuple[list[str], list[str]]:
    """(lines describing differences, keys ignored)."""
    ignored = sorted(k for k in {*base, *new} if any(fnmatch.fnmatch(k, p) for p in ignore))
    diffs: list[str] = []
    for key in sorted({*base, *new} - set(ignored)):
        a, b = base.get(key, []), new.get(key, [])
        if a == b:
            continue
        first = next((i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), None)
        at = min(len(a), len(b)) if first is None else first
        diffs.append(f"  {key}: {len(a)} vs {len(b)} messages, first differing #{at}")
        if first is not None:
            diffs.append(f"    base: {a[first][:300]!r}\n    new:  {b[first][:300]!r}")
    return diffs, ignored


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("base", type=Path, help="the reference tree (e.g. /work/main)")
    parser.add_argument("new", type=Path, help="the tree under test")
    parser.add_argument("--scenario", action="append", default=[])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--faults", default=None, help="a fault plan for every scenario's run")
    parser.add_argument("--ignore", action="append", default=None, metavar="PATTERN")
    args = parser.parse_args()
    # ``--ignore none``: compare every key
    ignore = [p for p in args.ignore or [ROLE_KEYS] if p != "none"]
    differ = False
    plan = "" if args.faults is None else f" + {args.faults}"
    with tempfile.TemporaryDirectory() as folder:
        for scenario in args.scenario or ["paper_static", "paper_dynamic"]:
            run_id = f"same-{scenario}".replace("_", "-")
            files = [Path(folder) / f"{scenario}-{i}.mcap" for i in (0, 1)]
            for tree, path in zip((args.base, args.new), files, strict=True):
                record(tree, scenario, run_id, path, args.seed, args.faults)
            base, new = (recorded_payloads(path, run_id) for path in files)
            diffs, ignored = compare(base, new, ignore)
            total = sum(len(v) for k, v in base.items() if k not in ignored)
            extra = sum(len(new.get(k, [])) for k in ignored)
            verdict = "DIFFERENT" if diffs else "identical"
            print(
                f"{scenario} seed {args.seed}{plan}: {verdict} ({total} payloads compared; "
                f"{extra} on {len(ignored)} ignored keys, {ignore})"
            )
            print("\n".join(diffs)) if diffs else None
            differ = differ or bool(diffs)
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
