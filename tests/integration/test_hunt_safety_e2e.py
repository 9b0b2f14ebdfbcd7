"""The two safety failures the survivable hunt on drawn worlds found (README, Fault hunts), as
runs over the bus: each the hunt's world as a scenario file (hunt_worlds/), its minimal fault
plan and the hunt's seed, plus a few more seeds.

The hunt ran on 3a677f5. There both collide (16 and 1 obstacle contacts); since the avoidance
re-plans (41f25d4: plan_turn, the turn guard, the progress watchdog) neither does, so these
keep that so. The dropped commands' cause was the lockstep simulator stopping a robot at every
lost command (one pusher still for a tick while the other pushes: the box yaws); a driver now
holds the newest command until it times out (sim/drivers.py), and the deviation test fails
without that. What the delay still does to the pair (their decisions part) is the last test,
marked as the known failure it is.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pushwatch.analysis.agreement import recorded_agreement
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


@pytest.mark.xfail(
    strict=True,
    reason="known (issue 13): a partner state 3-4 ticks late gives each pusher a snapshot of "
    "two ticks (its own pose of k-1, the partner's of k-4 or k-5), so their formation "
    "decisions part: avoid_turn_l 32 ticks apart, one pusher stalled while the other drove, "
    "not delivered. Safe (0 contacts), not yet survived.",
)
def test_partner_states_late_with_jitter_the_pair_decides_as_one(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    recording = tmp_path / "run.mcap"
    summary = _run("delay_beside.toml", _state_delay(3, 1), 1, run_id, endpoint, tmp_path,
                   recording_path=str(recording))  # fmt: skip
    _assert_safe(summary)
    found = recorded_agreement(recording, run_id)
    assert found.longest_apart_ticks <= 2, found
    assert summary.success is True, summary.reason
