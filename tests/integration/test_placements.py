"""The composed placement is the same run as the separate processes, byte for byte.

Same scenario + seed + fault plan ⇒ identical recorded payloads on every bus key, whether the
nodes are five OS processes or five nodes of one process over one Zenoh session (DESIGN.md,
Placements) — with message faults, a kill and restart, a freeze, and disturbances too. The
recorder's derived ``/foxglove/scene`` is the same too: each scene shows data fixed by the run,
not by the order in which messages crossed the routers.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pushwatch.launch.report import RunReport
from tests.conftest import free_port
from tests.integration.runs import (
    figures,
    recorded_payloads,
    recorded_scenes,
    run,
    spec_for,
    wait_until_gone,
)

VOLATILE = {
    "wall_time_s", "real_time_factor", "run_id", "startup_s", "peak_rss_mb", "cpu_s",
    "recording", "ticks_per_s", "stepping_s", "rejected_messages",
}  # fmt: skip


def placed_run(
    placement: str, scenario: str, run_id: str, tmp_path: Path, **fields: object
) -> tuple[RunReport, dict[str, list[bytes]], list[bytes]]:
    path = tmp_path / f"{placement}.mcap"
    rid = f"{run_id}-{placement}"
    spec = spec_for(
        scenario, rid, f"tcp/127.0.0.1:{free_port()}", placement=placement,
        recording_path=str(path), **fields,
    )  # fmt: skip
    result = run(spec)
    assert result.returncode in (0, 1), result.stderr[-3000:]
    assert wait_until_gone(rid) == [], "processes outlived the run"
    return result.summary, recorded_payloads(path, rid), recorded_scenes(path)


@pytest.mark.parametrize(
    ("scenario", "seed", "plan"),
    [
        ("paper_static", 0, None),
        ("paper_static", 5, "perception_loss_30"),
        ("paper_static", 0, "command_loss"),
        ("paper_static", 0, "pusher_restart"),
        ("paper_dynamic", 2, "pusher_freeze"),
        ("paper_static_rough", 0, "box_shoved"),  # floor regions, and a plan's pushes
        ("paper_static_slip", 3, None),  # wheel noise drawn per robot and tick
        ("paper_static_spare", 0, "watcher_killed_in_cut"),  # a kill nobody cut off can ack
    ],
)
def test_composed_and_processes_record_the_same_payloads(
    scenario: str, seed: int, plan: str | None, run_id: str, tmp_path: Path
) -> None:
    runs = {
        placement: placed_run(placement, scenario, run_id, tmp_path, seed=seed, faults=plan)
        for placement in ("processes", "composed")
    }
    (report_p, keys_p, scenes_p), (report_c, keys_c, scenes_c) = runs["processes"], runs["composed"]
    assert report_p.success is True and report_p.deterministic is True
    assert figures(report_p, VOLATILE) == figures(report_c, VOLATILE)
    assert sorted(keys_p) == sorted(keys_c)
    different = [key for key in sorted(keys_p) if keys_p[key] != keys_c[key]]
    assert different == [], f"payloads differ on {different}"
    assert len(scenes_p) > 100
    assert scenes_p == scenes_c
    if plan is not None:
        assert any(key.startswith("faults/") for key in keys_p)


def test_a_composed_run_reports_one_process(run_id: str, endpoint: str) -> None:
    result = run(spec_for("paper_static", run_id, endpoint, placement="composed", record=False))
    assert result.returncode == 0, result.stderr[-3000:]
    report = result.summary
    # 438 (deterministic): the pushers decide from the perception both announced in their
    # states of the last tick (agents/strategy/agreement.py), turn by plan_turn, the smallest
    # turn to a clear corridor, and track the truck in turns of 3.5 m (wheels.py).
    assert report.success is True and report.ticks == 438
    assert report.mean_deviation_m is not None and report.mean_deviation_m < 0.0316
    assert set(report.peak_rss_mb) == {"composed"} and set(report.cpu_s) == {"composed"}


def test_the_realtime_clock_works_composed(run_id: str, endpoint: str) -> None:
    spec = spec_for(
        "paper_static", run_id, endpoint, placement="composed", clock="realtime", rate=8.0,
        record=False,
    )  # fmt: skip
    result = run(spec)
    assert result.returncode == 0, result.stderr[-3000:]
    report = result.summary
    assert report.success is True and report.clock == "realtime"
    assert report.obstacle_collisions == 0 and report.wheel_limit_violations == 0
    assert report.wall_time_s >= report.sim_time_s / 8.0  # paced to the wall clock, not flat out
