"""Issue 13 over the real bus, lockstep: the fail-safes the fault hunt found wanting."""

from __future__ import annotations

from pathlib import Path

import msgspec

from bus_schemas import messages as m
from tests.integration.runs import recorded_messages, run, spec_for, wait_until_gone

POSE_LOSS = """description = "sim/*/pose dropped with p = 0.144 for the whole run (hunt case 149)"
[[rule]]
name = "pose_loss"
keys = ["sim/*/pose"]
drop = { probability = 0.144 }
"""

POSE_LOSS_30 = """description = "every robot's own pose (the watcher's too) dropped with p = 0.3"
[[rule]]
name = "pose_loss"
keys = ["sim/*/pose"]
drop = { probability = 0.3 }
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


def test_the_watcher_too_bridges_pose_loss_by_dead_reckoning(
    tmp_path: Path, run_id: str, endpoint: str
) -> None:
    plan, recording = tmp_path / "plan.toml", tmp_path / "run.mcap"
    plan.write_text(POSE_LOSS_30)
    spec = spec_for(
        "paper_static", run_id, endpoint, faults=str(plan), seed=0, recording_path=str(recording)
    )
    result = run(spec)
    assert wait_until_gone(run_id) == [], "processes outlived the run"
    assert result.returncode == 0, result.stderr[-3000:]
    s = result.summary
    assert s.success is True and s.obstacle_collisions == 0 and s.wheel_limit_violations == 0
    assert s.deterministic is True
    # The watcher drove on its dead-reckoned pose over the ticks whose pose was withheld (its
    # state says so: pose_tick older than the tick), and stopped blind (a tick with a stop
    # command and no state) only beyond dead_reckoning_ticks in a row: rare at p = 0.3.
    states, commands = {}, {}
    for key, msg in recorded_messages(recording, run_id):
        if key == "agent/watcher/state":
            state = msgspec.json.decode(msg.payload, type=m.AgentState)
            states[state.header.tick] = state
        elif key == "agent/watcher/cmd":
            cmd = msgspec.json.decode(msg.payload, type=m.WheelCommand)
            commands[cmd.header.tick] = cmd
    reckoned = [t for t, st in states.items() if st.pose_tick < t]
    stopped_blind = [t for t in commands if t not in states]
    assert len(reckoned) > 0.2 * len(commands)
    assert len(stopped_blind) <= 2, stopped_blind
    assert all(commands[t].phi_l_radps + commands[t].phi_r_radps > 0 for t in reckoned[:50])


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
