"""Issue 13 over the real bus, lockstep: the fail-safes the fault hunt found wanting."""

from __future__ import annotations

from pathlib import Path

from tests.integration.runs import run, spec_for, wait_until_gone

POSE_LOSS = """description = "sim/*/pose dropped with p = 0.144 for the whole run (hunt case 149)"
[[rule]]
name = "pose_loss"
keys = ["sim/*/pose"]
drop = { probability = 0.144 }
"""

RESTART_LOSSY_STATES = """description = "pusher_l restarted with lossy partner states (hunt case 414)"
[[rule]]
name = "kill1"
kill = { process = "pusher_l", at_s = 16.2, restart_after_s = 0.8 }
[[rule]]
name = "drop2"
keys = ["agent/*/state"]
start_s = 0.0
end_s = 30.0
drop = { probability = 0.302 }
"""


def test_pose_loss_is_bridged_by_dead_reckoning(tmp_path: Path, run_id: str, endpoint: str) -> None:
    plan = tmp_path / "plan.toml"
    plan.write_text(POSE_LOSS)
    result = run(spec_for("paper_static", run_id, endpoint, faults=str(plan), seed=0))
    assert wait_until_gone(run_id) == [], "processes outlived the run"
    assert result.returncode == 0, result.stderr[-3000:]
    s = result.summary
    assert s.success is True and s.obstacle_collisions == 0 and s.wheel_limit_violations == 0
    # Stopping on every blind tick took 54.9 s (simulated) and a mean deviation of 40 mm;
    # without the fault it is 43.5 s and 1.0 mm.
    assert s.sim_time_s < 46.0 and s.mean_deviation_m is not None
    assert s.mean_deviation_m < 0.005


def test_a_pusher_restart_with_lossy_partner_states_is_delivered(
    tmp_path: Path, run_id: str, endpoint: str
) -> None:
    plan = tmp_path / "plan.toml"
    plan.write_text(RESTART_LOSSY_STATES)
    spec = spec_for("paper_static", run_id, endpoint, faults=str(plan), seed=1985162164)
    result = run(spec)
    assert wait_until_gone(run_id) == [], "processes outlived the run"
    assert result.returncode == 0, result.stderr[-3000:]
    s = result.summary
    assert s.success is True and s.obstacle_collisions == 0
    assert s.max_drive_without_box_m is not None and s.max_drive_without_box_m < 1.0
