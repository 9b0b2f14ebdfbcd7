"""Issue 13 over the real bus: restarts and lost inputs that the fault hunts found the lockstep
clock not accounting for (README, Fault hunts). Each run must reach the simulator's verdict,
trip no lockstep deadline (``deterministic``), and deliver the box safely.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from tests.integration.test_process_faults_e2e import (
    Recorded,
    assert_safe,
    faulted_run,
    moving,
)

# Both pushers down together for 0.33 s (the hunt's minimal case 24, kill2 shrunk).
TWO_PUSHERS_DOWN = """
[[rule]]
name = "kill1"
kill = { process = "pusher_r", at_s = 25.3, restart_after_s = 1.9 }

[[rule]]
name = "kill2"
kill = { process = "pusher_l", at_s = 26.6, restart_after_s = 0.33 }
"""


def plan_file(tmp_path: Path, text: str) -> str:
    path = tmp_path / "plan.toml"
    path.write_text(text)
    return str(path)


def delivered_run(plan: str, run_id: str, endpoint: str, tmp_path: Path, **fields: Any) -> Recorded:
    recording = tmp_path / "run.mcap"
    result = faulted_run(plan, run_id, endpoint, recording, **fields)
    summary = assert_safe(result)  # a verdict, and no lockstep deadline tripped
    assert result.returncode == 0 and summary.success is True, summary
    return Recorded(recording, run_id)


def test_both_pushers_down_at_once_the_first_back_waits_for_nobody_and_reports_the_second(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    """pusher_l comes back (tick 270) while pusher_r is still down (until 272): the launcher
    starts it knowing that its partner is down, so it holds still without waiting for the
    partner's state, and when pusher_r comes back it says so — the word the simulator waits
    for before tick 272."""
    rec = delivered_run(plan_file(tmp_path, TWO_PUSHERS_DOWN), run_id, endpoint, tmp_path)
    steps = [(e.kind, e.header.tick) for e in rec.events("faults/sim")]
    assert steps == [
        ("fault_kill", 253), ("fault_kill", 266), ("fault_restart", 270), ("fault_restart", 272),
    ]  # fmt: skip
    assert rec.events("events/sim") and not [
        e for e in rec.events("events/sim") if e.kind == "lockstep_deadline"
    ]
    # pusher_l's second life answers every tick from its restart on, holding still while its
    # partner is gone.
    second_life = [c for c in rec.commands("pusher_l") if c.header.tick >= 270]
    assert [c.header.tick for c in second_life[:2]] == [270, 271]
    assert not any(moving(c) for c in second_life[:2])
    back = [
        (e.kind, e.header.tick, e.detail.split()[0])
        for e in rec.events("events/pusher_l")
        if e.kind in ("peer_back", "peer_restarted") and e.header.tick >= 270
    ]
    assert back == [("peer_back", 272, "pusher_r"), ("peer_restarted", 272, "pusher_r")]
    # Together again: the pair moves on.
    assert any(moving(c) for c in rec.commands("pusher_r") if c.header.tick > 275)
