"""The human summary reads like a short report: grouped, in mm and s, no JSON keys."""

from __future__ import annotations

import re

from rich.console import Console

from pushwatch.launch.progress import ProgressView
from pushwatch.launch.report import RunReport, TeamReport, UnplannedExit
from pushwatch.launch.summary import summary


def report(**fields: object) -> RunReport:
    base: dict[str, object] = dict(
        success=True, reason="box delivered to the truck", sim_time_s=45.0, wall_time_s=1.05,
        final_distance_m=0.979, mean_deviation_m=0.00091, max_deviation_m=0.0037,
        obstacle_collisions=0, wheel_limit_violations=0, seed=3, clock="lockstep",
        scenario="paper_static", ticks=450, deterministic=True, run_id="r1",
        real_time_factor=91.2, stepping_s=0.49, startup_s=0.40,
        cpu_s={"sim": 0.8, "watcher": 0.3}, peak_rss_mb={"sim": 88.0, "watcher": 71.0},
        rejected_messages={"sim": 0, "watcher": 2}, recording="runs/x.mcap",
        min_clearance_m=0.234, max_drive_without_box_m=0.0,
    )  # fmt: skip
    base.update(fields)
    return RunReport(**base)  # type: ignore[arg-type]


def text_of(renderable: object) -> str:
    console = Console(width=200, record=True, color_system=None)
    console.print(renderable)
    return console.export_text()


def test_a_delivered_run_reads_as_grouped_facts_in_human_units() -> None:
    text = text_of(summary(report()))
    first = text.splitlines()[0]
    assert first == "paper_static · seed 3 · lockstep — DELIVERED: box delivered to the truck"
    labels = [line.split()[0] for line in text.splitlines()[1:7]]
    assert labels == ["outcome", "formation", "safety", "speed", "recording", "process"]
    assert "mean 0.9 mm, max 3.7 mm" in text
    assert "45.0 s simulated in 450 ticks, 0.98 m from the truck, repeatable" in text
    assert "0 obstacle collisions, 0 wheel-limit violations, box at least 23.4 cm" in text
    assert "without the box" not in text
    assert "1.05 s wall (start-up 0.40 s, stepping 0.49 s), 91× real time" in text
    assert re.search(r"watcher\s+0\.30\s+71\s+2", text)
    assert "_m " not in text and "mean_deviation" not in text  # no JSON keys


def test_a_failed_run_says_so_with_its_exits_and_the_recordings_failure() -> None:
    exits = [UnplannedExit(process="pusher_l", signal="SIGKILL", exit_code=None,
                           sim_time_s=8.2, restarted=False)]  # fmt: skip
    text = text_of(
        summary(
            report(
                success=False, reason="pusher_l killed by SIGKILL at sim 8.2 s",
                mean_deviation_m=None, max_deviation_m=None, final_distance_m=None, ticks=None,
                deterministic=None, unplanned_exits=exits, recording_error="No space left",
                obstacle_collisions=1,
            )
        )
    )  # fmt: skip
    assert "FAILED: pusher_l killed by SIGKILL at sim 8.2 s — the RECORDING FAILED" in text
    assert "formation" not in text  # no deviation without a verdict
    assert "1 obstacle collision," in text
    assert "pusher_l SIGKILL at sim 8.2 s: not restarted" in text
    assert "FAILED: No space left" in text


def test_the_live_line_shows_how_far_along_the_run_is() -> None:
    view = ProgressView("paper_static", enabled=False, limit_s=180.0)
    view.update_truth(0.0, 14.0, 0.0)
    view.update_truth(20.0, 7.0, 0.0012)
    text = text_of(view._render())
    assert "to go  7.00 m" in text
    assert "t =  20.0 / 180 s" in text
    assert "dev   1.2 mm" in text
    bar = re.search(r"([━╸╺─]+)", text)
    assert bar is not None and 9 <= sum(c == "━" for c in bar.group(1)) <= 11  # half of 20


def test_a_stalled_run_says_when_and_why_the_formation_stopped() -> None:
    from pushwatch.launch.report import Stall

    why = "avoid_turn_r: no progress for 33 steps (bound 32)"
    stall = Stall(pusher="pusher_l", sim_time_s=22.3, reason=why)
    text = text_of(summary(report(success=False, reason="time limit", stall=stall)))
    rows = {line.split()[0]: line for line in text.splitlines()[1:]}
    assert "stalled" in rows
    assert rows["stalled"].split(None, 1)[1].rstrip() == f"at sim 22.3 s (pusher_l): {why}"
    assert "stalled" not in text_of(summary(report()))


def test_a_run_of_several_teams_has_a_line_per_team() -> None:
    def team(name: str, success: bool, at_s: float) -> TeamReport:
        return TeamReport(
            team=name, success=success, reason="r", sim_time_s=at_s, final_distance_m=0.99,
            mean_deviation_m=0.0001, max_deviation_m=0.0024, min_clearance_m=0.395,
            collisions=0 if success else 2, wheel_limit_violations=0,
        )  # fmt: skip

    teams = [team("a", True, 43.8), team("b", False, 60.0)]
    text = text_of(summary(report(teams=teams, success=False, reason="time limit reached")))
    lines = text.splitlines()
    labels = [line.split()[0] for line in lines[1:6]]
    assert labels == ["outcome", "formation", "safety", "team", "team"]
    assert lines[4].split()[:3] == ["team", "a", "DELIVERED"]
    assert "DELIVERED at 43.8 s, 0.99 m from its truck, deviation mean 0.1 mm, max 2.4 mm" in text
    assert "clearance 39.5 cm, 0 collisions, 0 wheel-limit violations" in text
    assert lines[5].split()[:4] == ["team", "b", "NOT", "delivered,"]
    assert "2 collisions" in lines[5]
    assert "team" not in text_of(summary(report()))  # one team: no team lines
