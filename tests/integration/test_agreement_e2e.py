"""Agreement under loss, over the real bus: with 40 % perception loss at each pusher (a draw per
link, so the two lose different perceptions) both pushers decide from the same perception, so
their modes agree and they start pushing at the same tick (issue 12).

Each pusher's AgentState of tick k carries the mode it is in at k; the recording has them all.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pushwatch.analysis.agreement import recorded_agreement
from tests.integration.runs import run, spec_for, wait_until_gone

LOSS_40 = (
    '[[rule]]\nname = "perception_loss"\nkeys = ["agent/watcher/perception"]\n'
    "drop = { probability = 0.4 }\n"
)


@pytest.mark.parametrize(
    ("scenario", "seed"),
    [("paper_dynamic", 9), ("paper_dynamic", 3), ("paper_static", 0), ("paper_static", 3)],
)
def test_with_40_percent_perception_loss_both_pushers_keep_one_mode(
    scenario: str, seed: int, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    plan = tmp_path / "loss40.toml"
    plan.write_text(LOSS_40)
    recording = tmp_path / "run.mcap"
    spec = spec_for(
        scenario, run_id, endpoint, seed=seed, faults=str(plan), recording_path=str(recording)
    )
    result = run(spec)
    assert wait_until_gone(run_id) == [], "processes outlived the run"
    assert result.returncode == 0, result.stderr[-3000:]
    summary = result.summary
    assert summary.success is True and summary.deterministic is True
    assert summary.obstacle_collisions == 0 and summary.wheel_limit_violations == 0
    found = recorded_agreement(recording, run_id)
    assert summary.ticks is not None
    assert found.ticks_compared >= summary.ticks - 1  # a state of both for (nearly) every tick
    assert found.longest_apart_ticks <= 1, found
    assert found.start_gap_ticks == 0, found  # they start pushing at the same tick
