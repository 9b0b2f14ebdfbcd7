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


# The watcher killed at 7.5 s and back at 7.7 s, its perception 2 ± 1 ticks late meanwhile
# (the hunt's case 267 as shrunk).
WATCHER_BACK_LATE = """
[[rule]]
name = "kill1"
kill = { process = "watcher", at_s = 7.5, restart_after_s = 0.2 }

[[rule]]
name = "delay2"
keys = ["agent/watcher/perception"]
start_s = 0.0
end_s = 30.0
delay = { ticks = 2, jitter_ticks = 1 }
"""


def test_a_restarted_watcher_whose_perception_is_late_is_not_waited_for_in_wall_time(
    run_id: str, tmp_path: Path
) -> None:
    """Back at tick 77, the watcher sent nothing for 76 (it was dead) and its first perception,
    of 77, is held 1–3 ticks: the pushers count 76 as settled by the watcher's absence instead
    of waiting for a perception that could only come once the clock moved on. Twice, the same
    payloads (the hunt found the two recordings apart)."""
    from tests.conftest import free_port

    plan = plan_file(tmp_path, WATCHER_BACK_LATE)
    runs = []
    for i in range(2):
        rid, folder = f"{run_id}{i}", tmp_path / f"r{i}"
        folder.mkdir()
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        runs.append(delivered_run(plan, rid, endpoint, folder, placement="composed"))
    first, second = (dict(r.payloads) for r in runs)
    steps = [(e.kind, e.header.tick) for e in runs[0].events("faults/sim")]
    assert steps == [("fault_kill", 75), ("fault_restart", 77)]
    for robot in ("pusher_l", "pusher_r"):  # every tick of theirs answered, none held back
        ticks = [c.header.tick for c in runs[0].commands(robot)]
        assert ticks[:120] == list(range(120)), robot
    assert first.keys() == second.keys()
    for key in first:
        assert first[key] == second[key], key


# The robots' own poses lost with p = 0.325 for the first 15 s (the hunt's minimal case, seed
# 1407553530): pusher_r reads no pose of its own before tick 4, pusher_l none before tick 2.
POSES_LOST = """
[[rule]]
name = "drop2"
keys = ["sim/*/pose"]
start_s = 0.0
end_s = 15.0
drop = { probability = 0.325 }
"""
POSES_LOST_SEED = 1407553530


def test_a_pusher_that_has_read_no_pose_yet_still_says_so_each_tick(
    run_id: str, tmp_path: Path
) -> None:
    """Its partner waits for its state of each tick; with no pose ever read, none left, and
    pusher_l at tick 2 waited the deadline for pusher_r's state of tick 1. Now the state leaves
    without a pose (``has_pose`` false), which settles the wait: no deadline, and the composed
    run and the run in separate processes record the same payloads."""
    from bus_schemas import messages as m
    from tests.conftest import free_port

    plan = plan_file(tmp_path, POSES_LOST)
    runs = []
    for placement in ("composed", "processes"):
        rid, folder = f"{run_id}{placement[0]}", tmp_path / placement
        folder.mkdir()
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        runs.append(
            delivered_run(plan, rid, endpoint, folder, placement=placement, seed=POSES_LOST_SEED)
        )
    rec = runs[0]
    assert not [e for e in rec.events("events/sim") if e.kind == "lockstep_deadline"]
    for robot, first_pose in (("pusher_r", 4), ("pusher_l", 2)):
        states = rec.decoded(m.AgentState, f"agent/{robot}/state")
        blank = [s.header.tick for s in states if not s.has_pose]
        assert blank == list(range(first_pose)), robot
        assert [s.header.tick for s in states[: first_pose + 1]] == list(range(first_pose + 1))
    first, second = (dict(r.payloads) for r in runs)
    assert first.keys() == second.keys()
    for key in first:
        assert first[key] == second[key], key


# pusher_l killed at 10 s and back at 12 s, every pusher's state 2 ticks late.
PUSHER_BACK_STATES_LATE = """
[[rule]]
name = "kill1"
kill = { process = "pusher_l", at_s = 10.0, restart_after_s = 2.0 }

[[rule]]
name = "delay2"
keys = ["agent/*/state"]
delay = { ticks = 2 }
"""


def test_a_restarted_pusher_whose_states_are_late_is_taken_for_a_new_life_in_time(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    """The same as the watcher's, for the partner's state: pusher_l sent nothing for tick 119
    (dead), and its state of 120 is held 2 ticks, so pusher_r counts 119 as settled by the
    absence. Its old life's late states (of 98, 99) do not pass it off as reconnected: its
    new life's first state says it restarted, and the pair forms again."""
    plan = plan_file(tmp_path, PUSHER_BACK_STATES_LATE)
    rec = delivered_run(plan, run_id, endpoint, tmp_path, placement="composed")
    said = [
        (e.kind, e.header.tick)
        for e in rec.events("events/pusher_r")
        if e.kind.startswith("peer_") and e.detail.startswith("pusher_l")
    ]
    assert said == [("peer_lost", 100), ("peer_back", 120), ("peer_restarted", 120)]
    ticks = [c.header.tick for c in rec.commands("pusher_r")]
    assert ticks[:140] == list(range(140))  # none held back


# pusher_l killed at 16.4 s and back at 17.9 s, the watcher's perception 1 tick late (found
# by a hunt of restarts with late inputs, seed 13, case 4).
PUSHER_BACK_PERCEPTION_LATE = """
[[rule]]
name = "kill1"
kill = { process = "pusher_l", at_s = 16.4, restart_after_s = 1.5 }

[[rule]]
name = "delay2"
keys = ["agent/watcher/perception"]
delay = { ticks = 1 }
"""


def test_a_restarted_pusher_does_not_wait_for_a_perception_sent_before_it_was_started(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    """Its first tick (179) needs the perception of 178 settled; that one left before the new
    process existed, and the one of 179 is held a tick: a pusher announces nothing from
    before it joined, so nothing from then is waited for."""
    plan = plan_file(tmp_path, PUSHER_BACK_PERCEPTION_LATE)
    rec = delivered_run(plan, run_id, endpoint, tmp_path, placement="composed", seed=785433249)
    second_life = [c.header.tick for c in rec.commands("pusher_l") if c.header.tick >= 179]
    assert second_life[:20] == list(range(179, 199))
