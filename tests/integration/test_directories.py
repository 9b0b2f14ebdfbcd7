"""A run's payloads do not depend on the directory its code runs from.

The same tree copied twice, into folders whose paths differ in length (so a path in a seed, a
hash, a message or a buffer size would show), runs the same scenario + seed + plan from each:
every recorded payload must be equal. The recording's metadata names paths, and may; the
payloads may not. Each run is checked to have run its own copy (``ran_from``).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pushwatch.launch.spec import to_argv
from tests.conftest import free_port
from tests.integration.elsewhere import copy_source_tree, ran_from, run_from
from tests.integration.runs import recorded_payloads, spec_for, wait_until_gone

# Two folder names 5 and 90 characters long.
FOLDERS = ("a", "b-" + "a-much-longer-folder-name-" * 3 + "x" * 10)


def run_in(tree: Path, scenario: str, rid: str, recording: Path, **fields: object) -> None:
    spec = spec_for(
        scenario, rid, f"tcp/127.0.0.1:{free_port()}", recording_path=str(recording), **fields
    )
    result = run_from(tree, *to_argv(spec))
    assert result.returncode in (0, 1), result.stderr[-3000:]
    assert wait_until_gone(rid) == [], "processes outlived the run"
    assert result.summary.deterministic is True
    assert ran_from(recording) == tree, "the run did not run the copy it was started from"


@pytest.mark.parametrize(
    ("scenario", "seed", "plan", "placement"),
    [
        ("paper_dynamic", 2, "pusher_freeze", "composed"),  # the case reported
        ("paper_dynamic", 2, "pusher_freeze", "processes"),  # a freeze as SIGSTOP/SIGCONT
        ("paper_static", 5, "perception_loss_30", "composed"),  # the hashed fault draws
    ],
)
def test_copies_in_two_directories_record_the_same_payloads(
    scenario: str, seed: int, plan: str, placement: str, run_id: str, tmp_path: Path
) -> None:
    payloads = []
    for i, folder in enumerate(FOLDERS):
        tree = copy_source_tree(tmp_path / folder)
        rid, recording = f"{run_id}-{i}", tmp_path / f"{i}.mcap"
        run_in(tree, scenario, rid, recording, seed=seed, faults=plan, placement=placement)
        payloads.append(recorded_payloads(recording, rid))
    near, far = payloads
    assert sorted(near) == sorted(far)
    assert any(key.startswith("faults/") for key in near)
    different = [key for key in sorted(near) if near[key] != far[key]]
    assert different == [], f"payloads differ on {different}"
