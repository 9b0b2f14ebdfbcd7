"""The two safety failures the survivable hunt on drawn worlds found (README, Fault hunts), as
runs over the bus: each the hunt's world as a scenario file (hunt_worlds/), its minimal fault
plan and the hunt's seed, plus a few more seeds.

The hunt ran on 3a677f5. There both collide (16 and 1 obstacle contacts); since the avoidance
re-plans (41f25d4: plan_turn, the turn guard, the progress watchdog) neither does, so these
keep that so. The dropped commands' cause was the lockstep simulator stopping a robot at every
lost command (one pusher still for a tick while the other pushes: the box yaws); a driver now
holds the newest command until it times out (sim/drivers.py), and the deviation test fails
without that. What the delay did to the pair (their decisions parted) is the last test: both
now step the same snapshots in order (agents/strategy/snapshots.py).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pushwatch.analysis.agreement import Agreement, recorded_agreement
from pushwatch.launch.report import RunReport
from tests.integration.runs import run, spec_for, wait_until_gone

WORLDS = Path(__file__).parent / "hunt_worlds"
MIN_BOX_CLEARANCE_M = 0.05  # the survivable space's box_clearance invariant

# Case 396's minimal plan: only the pushers' states, 3 ticks late, for the first 30 s.
STATE_DELAY = (
    '[[rule]]\nname = "delay1"\nkeys = ["agent/*/state"]\nstart_s = 0.0\nend_s = 30.0\n'
    "delay = { ticks = {ticks}{jitter} }\n"
)
# Case 253's minimal plan: every robot's wheel commands dropped at the simulator.
COMMAND_DROP = (
    '[[rule]]\nname = "drop1"\nkeys = ["agent/*/cmd"]\nstart_s = 0.0\nend_s = 30.0\n'
    "drop = { probability = 0.284 }\n"
)


def _state_delay(ticks: int, jitter_ticks: int = 0) -> str:
    jitter = f", jitter_ticks = {jitter_ticks}" if jitter_ticks else ""
    return STATE_DELAY.replace("{ticks}", str(ticks)).replace("{jitter}", jitter)


def _run(
    world: str, plan_text: str, seed: int, run_id: str, endpoint: str, tmp_path: Path, **kw: object
) -> RunReport:
    plan = tmp_path / "plan.toml"
    plan.write_text(plan_text)
    spec = spec_for(
        str(WORLDS / world), run_id, endpoint, placement="composed", seed=seed,
        faults=str(plan), **kw,
    )  # fmt: skip
    result = run(spec)
    assert wait_until_gone(run_id) == [], "processes outlived the run"
    assert result.returncode in (0, 1), result.stderr[-3000:]
    return result.summary


def _assert_safe(summary: RunReport) -> None:
    assert summary.obstacle_collisions == 0, summary
    assert summary.wheel_limit_violations == 0, summary
    assert summary.min_clearance_m is not None
    assert summary.min_clearance_m > MIN_BOX_CLEARANCE_M, summary
    assert summary.deterministic is True


@pytest.mark.parametrize("seed", [1385145237, 1, 4])  # the hunt's, and two more
def test_partner_states_three_ticks_late_keep_the_box_off_the_obstacle(
    seed: int, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    summary = _run("delay_beside.toml", _state_delay(3), seed, run_id, endpoint, tmp_path,
                   record=False)  # fmt: skip
    _assert_safe(summary)
    assert summary.success is True, summary.reason


@pytest.mark.parametrize("seed", [2112253530, 1, 3])  # the hunt's, and two more
def test_dropped_wheel_commands_keep_the_box_off_the_obstacle(
    seed: int, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    summary = _run("cmd_ahead.toml", COMMAND_DROP, seed, run_id, endpoint, tmp_path,
                   record=False)  # fmt: skip
    _assert_safe(summary)
    assert summary.success is True, summary.reason
    # A lost command leaves the robot on the one before (sim/drivers.py), so the loss no longer
    # yaws the box: the lossless formation's millimetre (a stop per lost command: 4.6-7.9 mm).
    assert summary.mean_deviation_m is not None and summary.mean_deviation_m < 0.002, summary


# Each pusher loses its own 40 % of the perceptions, on top of the late states.
PERCEPTION_LOSS_40 = (
    '[[rule]]\nname = "perception_loss"\nkeys = ["agent/watcher/perception"]\n'
    "drop = { probability = 0.4 }\n"
)


@pytest.mark.parametrize("seed", [1, 2, 4])
def test_partner_states_late_with_jitter_the_pair_decides_as_one(
    seed: int, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    """Before the snapshots were stepped in order (agents/strategy/snapshots.py) each pusher
    decided from its own pose of k-1 and the partner's of k-4 or k-5: modes up to 3 ticks
    apart, starts 2 apart (and, before the stall fix, one pusher stalled while the other drove).
    Now both step the same snapshots, the late ones predicted: as one, as without the delay."""
    summary, found = _delayed_run(seed, "", run_id, endpoint, tmp_path)
    assert found.longest_apart_ticks <= 1, found
    assert found.start_gap_ticks == 0, found
    # The undelayed run's formation (0.1 mm mean; 21 mm with a rigidly carried partner pose).
    assert summary.mean_deviation_m is not None and summary.mean_deviation_m < 0.001, summary


@pytest.mark.parametrize("seed", [1, 3])
def test_partner_states_late_and_perceptions_lost_the_pair_stays_formed(
    seed: int, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    """Both at once: a pusher cannot know which perceptions its partner lost since its last
    state, so while the states are late each guesses (agreement.py: the partner holds every
    newer tick) and a wrong guess can put them a few ticks apart, mostly at the start (seed 3:
    starts 2 ticks apart, as before this change). The formation holds all the same."""
    summary, found = _delayed_run(seed, PERCEPTION_LOSS_40, run_id, endpoint, tmp_path)
    assert found.longest_apart_ticks <= 3, found
    assert summary.mean_deviation_m is not None and summary.mean_deviation_m < 0.001, summary


def _delayed_run(
    seed: int, more: str, run_id: str, endpoint: str, tmp_path: Path
) -> tuple[RunReport, Agreement]:
    recording = tmp_path / "run.mcap"
    summary = _run("delay_beside.toml", _state_delay(3, 1) + more, seed, run_id, endpoint,
                   tmp_path, recording_path=str(recording))  # fmt: skip
    _assert_safe(summary)
    assert summary.success is True, summary.reason
    return summary, recorded_agreement(recording, run_id)
