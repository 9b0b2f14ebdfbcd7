"""Does a run's recording depend on where its code lives? Every shipped plan, from two copies.

The tree is copied into two folders whose paths differ in length (tests/integration/elsewhere);
each (scenario, plan) runs once from each copy, lockstep, and one row says whether the recorded
payloads are the same, and if not on which keys (tests/integration/test_directories.py pins
three cases; this covers the rest):

    .venv/bin/python -m benchmarks.directory_matrix                      # both paper scenarios
    .venv/bin/python -m benchmarks.directory_matrix --scenarios paper_dynamic \\
        --plans pusher_freeze,burst_loss --seed 3 --placement processes

Exits 1 if any row differs. Runs one at a time (2 x 13 x 2 runs of 45-60 s simulated take
about 3 minutes composed on two shared cores).
"""

from __future__ import annotations

import argparse
import secrets
import sys
import tempfile
from pathlib import Path

from pushwatch.faults.plan import builtin_names as shipped_plans
from pushwatch.launch.spec import to_argv
from tests.conftest import free_port
from tests.integration.elsewhere import copy_source_tree, ran_from, run_from
from tests.integration.runs import recorded_payloads, spec_for

FOLDERS = ("a", "b-" + "a-much-longer-folder-name-" * 3 + "x" * 10)


def payloads_from(
    tree: Path, scenario: str, plan: str, seed: int, placement: str, recording: Path
) -> tuple[int, dict[str, list[bytes]]]:
    rid = f"dirs-{secrets.token_hex(4)}"
    spec = spec_for(
        scenario, rid, f"tcp/127.0.0.1:{free_port()}", seed=seed, faults=plan,
        placement=placement, recording_path=str(recording),
    )  # fmt: skip
    result = run_from(tree, *to_argv(spec))
    if result.returncode not in (0, 1):
        sys.exit(f"{scenario} {plan}: exit {result.returncode}: {result.stderr[-500:]}")
    if ran_from(recording) != tree:
        sys.exit(f"{scenario} {plan}: the run did not run the copy in {tree}")
    return result.returncode, recorded_payloads(recording, rid)


def row(trees: list[Path], scenario: str, plan: str, seed: int, placement: str) -> bool:
    """Prints the (scenario, plan) row; True if both copies recorded the same payloads."""
    runs = [
        payloads_from(tree, scenario, plan, seed, placement, tree.parent / f"{i}.mcap")
        for i, tree in enumerate(trees)
    ]
    (code_a, near), (code_b, far) = runs
    different = [key for key in sorted(near.keys() | far.keys()) if near.get(key) != far.get(key)]
    verdict = "same" if not different else f"DIFFER on {', '.join(different)}"
    print(f"{scenario:16} {plan:22} exit {code_a},{code_b}  {verdict}", flush=True)
    return not different


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="paper_static,paper_dynamic")
    parser.add_argument("--plans", default=",".join(shipped_plans()))
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--placement", choices=("composed", "processes"), default="composed")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="pushwatch-dirs-") as scratch:
        trees = [copy_source_tree(Path(scratch) / name / "tree") for name in FOLDERS]
        print(f"seed {args.seed}, {args.placement}, copies in {', '.join(map(str, trees))}")
        same = [
            row(trees, scenario, plan, args.seed, args.placement)
            for scenario in args.scenarios.split(",")
            for plan in args.plans.split(",")
        ]
    print(f"{sum(same)} of {len(same)} the same")
    return 0 if all(same) else 1


if __name__ == "__main__":
    sys.exit(main())
