"""Issue 4 over the real bus: named fault cases, the invariants that always hold, determinism."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from tests.integration.runs import (
    RunResult,
    figures,
    recorded_messages,
    recorded_payloads,
    run,
    spec_for,
    wait_until_gone,
)

VOLATILE = {
    "wall_time_s", "real_time_factor", "run_id", "startup_s", "peak_rss_mb", "cpu_s",
    "recording", "ticks_per_s", "stepping_s",
}  # fmt: skip


def faulted_run(plan: str, run_id: str, endpoint: str, **fields: Any) -> RunResult:
    result = run(spec_for("paper_static", run_id, endpoint, faults=plan, **fields))
    assert wait_until_gone(run_id) == [], "processes outlived the run"
    return result


# The levels that must deliver the box (README, Faults): up to 50 % random perception loss,
# bursts, 10 % command loss, 200 ms perception delay, duplication and reordering, a 3 s
# watcher partition.
DELIVERED = [
    "perception_loss_10", "perception_loss_30", "perception_loss_50", "burst_loss",
    "command_loss", "perception_delay", "dup_reorder", "watcher_partition_3s",
]  # fmt: skip


@pytest.mark.parametrize("plan", DELIVERED)
def test_named_fault_case_delivers_the_box_safely(
    plan: str, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    recording = tmp_path / "run.mcap"
    result = faulted_run(plan, run_id, endpoint, recording_path=str(recording))
    assert result.returncode == 0, result.stderr[-3000:]
    summary = result.summary
    assert summary.success is True, summary
    assert summary.obstacle_collisions == 0 and summary.wheel_limit_violations == 0
    assert summary.deterministic is True  # no lockstep deadline: faults never stall it
    faults = [
        codec.decode(m.Event, payload)
        for key, payloads in recorded_payloads(recording, run_id).items()
        if key.startswith("faults/")
        for payload in payloads
    ]
    assert faults, "every injected fault is published as an event"
    assert all(f.kind.startswith("fault_") for f in faults)


def test_same_seed_and_plan_give_the_same_run_and_the_same_payloads(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    from tests.conftest import free_port

    runs = []
    for i in range(2):
        path = tmp_path / f"r{i}.mcap"
        rid = f"{run_id}{i}"
        result = faulted_run(
            "perception_loss_30", rid, f"tcp/127.0.0.1:{free_port()}", seed=5,
            recording_path=str(path),
        )  # fmt: skip
        assert result.returncode == 0, result.stderr[-3000:]
        runs.append((figures(result.summary, VOLATILE), recorded_payloads(path, rid)))
    assert runs[0][0] == runs[1][0]
    assert runs[0][1] == runs[1][1]


def test_beyond_the_levels_the_team_stops_safely_instead_of_running_off(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    """98 % perception loss (README sweep: success falls above 95 %): the box slips out of the
    formation, each pusher stops once it has lost the box, nobody collides."""
    plan = tmp_path / "p98.toml"
    plan.write_text(
        '[[rule]]\nname = "sweep"\nkeys = ["agent/watcher/perception"]\n'
        "drop = { probability = 0.98 }\n"
    )
    recording = tmp_path / "run.mcap"
    result = faulted_run(str(plan), run_id, endpoint, recording_path=str(recording))
    assert result.returncode == 1, result.stderr[-3000:]
    summary = result.summary
    assert summary.success is False and summary.reason == "time limit reached"
    assert summary.obstacle_collisions == 0 and summary.wheel_limit_violations == 0
    seen: dict[str, set[int]] = {"pusher_l": set(), "pusher_r": set()}
    moving: dict[str, list[int]] = {"pusher_l": [], "pusher_r": []}
    lost_box: set[str] = set()
    for topic, msg in recorded_messages(recording, run_id):
        if topic.startswith("sim/pusher") and topic.endswith("/box"):
            box = codec.decode(m.BoxSensing, msg.payload)
            if any(0.0 <= r < box.range_max_m for r in box.ranges_m):
                seen[box.robot].add(box.header.tick)
        elif topic.startswith("agent/pusher") and topic.endswith("/cmd"):
            cmd = codec.decode(m.WheelCommand, msg.payload)
            if cmd.phi_l_radps != 0.0 or cmd.phi_r_radps != 0.0:
                moving[cmd.robot].append(cmd.header.tick)
        elif topic.startswith("events/pusher"):
            event = codec.decode(m.Event, msg.payload)
            if event.kind == "box_lost":
                lost_box.add(event.source)
    assert lost_box, "a pusher noticed that it lost the box"
    # A pusher drives only while it has seen the box within the bound (box_lost_ticks = 10).
    for robot, ticks in moving.items():
        blind = [t for t in ticks if not seen[robot] & set(range(t - 10, t + 1))]
        assert blind == [], (robot, blind[:10])
    # Stopped near the box, not driven off to the truck without it.
    assert summary.max_deviation_m is not None and summary.max_deviation_m < 1.5


def test_a_bad_fault_plan_is_refused_before_anything_starts(
    tmp_path: Path, run_id: str, endpoint: str
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[[rule]]\nname = "x"\nkeys = ["agent/**"]\ndrop = { probability = 2.0 }\n')
    result = faulted_run(str(bad), run_id, endpoint)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.toml" in lines[0] and "probability" in lines[0]
