"""Several teams in one world, end to end (issue 14, item 6): the shipped two_teams scenario
(paper_static twice, lanes 12 m apart) and two_teams_dynamic (team b's truck moving) are
delivered by both teams with 0 collisions and 0 wheel-limit violations; the report, the
recording and the analysis say so per team (a team that delivered first: its figures as at
its delivery); each team's messages are on its own prefix; and the two placements record the
same payloads."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from pushwatch.launch.report import RunReport
from tests.integration.runs import figures
from tests.integration.test_placements import VOLATILE, placed_run

TEAMS = ("a", "b")


def team_scenes(path: Path) -> dict[str, list[bytes]]:
    """Each team's derived Foxglove scene (``/foxglove/team/<name>/scene``), in order."""
    from pushwatch.recording.mcap_reader import iter_messages

    topics = {f"/foxglove/team/{team}/scene": team for team in TEAMS}
    scenes: dict[str, list[bytes]] = {team: [] for team in TEAMS}
    for msg in iter_messages(path, keys=list(topics)):
        scenes[topics[msg.topic]].append(msg.payload)
    return scenes


def assert_both_delivered_safely(report: RunReport) -> None:
    assert report.success is True and report.deterministic is True, report.reason
    assert report.reason == "every team's box delivered"
    assert [t.team for t in report.teams] == list(TEAMS)
    for team in report.teams:
        assert team.success, team
        assert team.collisions == 0 and team.wheel_limit_violations == 0
        assert team.final_distance_m <= 1.0
        assert team.max_deviation_m < 0.005
        assert team.min_clearance_m is not None and team.min_clearance_m > 0.2
    assert report.obstacle_collisions == 0 and report.wheel_limit_violations == 0
    assert report.sim_time_s == max(t.sim_time_s for t in report.teams)


def assert_keys_per_team(keys: dict[str, list[bytes]]) -> None:
    """Every team's robots publish and hear on its prefix alone; the run's keys are the
    simulator's events, the world's clock and the run's summary (and the recorder's)."""
    for key in keys:
        if key.startswith("team/"):
            team, rest = key.split("/")[1], key.split("/", 2)[2]
            assert team in TEAMS, key
            robot = rest.split("/")[1] if rest.startswith(("agent/", "sim/")) else None
            if robot is not None and robot != "clock":
                assert robot.startswith(f"{team}_"), key  # no robot of b under a's prefix
        else:
            assert key in ("sim/clock", "truth/summary") or key.startswith("events/"), key
    for team in TEAMS:
        for rest in ("sim/clock", "truth/state", "truth/summary", "truth/world"):
            assert f"team/{team}/{rest}" in keys
        assert f"team/{team}/agent/{team}_pusher_l/cmd" in keys


@pytest.mark.parametrize("scenario", ["two_teams", "two_teams_dynamic"])
def test_two_teams_composed_deliver_and_the_analysis_agrees_per_team(
    scenario: str, run_id: str, tmp_path: Path
) -> None:
    report, keys, _ = placed_run("composed", scenario, run_id, tmp_path)
    assert_both_delivered_safely(report)
    if scenario == "two_teams_dynamic":  # b follows its moving truck: a is done first
        a, b = report.teams
        assert a.sim_time_s < b.sim_time_s == report.sim_time_s
    assert_keys_per_team(keys)
    scenes = team_scenes(tmp_path / "composed.mcap")
    for name in TEAMS:  # each team's box and truck drawn in a scene of its own
        assert len(scenes[name]) > 100
        assert b'"id":"box"' in scenes[name][0] and b'"id":"truck"' in scenes[name][0]
    out = tmp_path / "analysis"
    done = subprocess.run(
        [sys.executable, "-m", "pushwatch", "analyze", str(tmp_path / "composed.mcap"),
         "--out", str(out), "--json", "--no-animation"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    analysis = json.loads(done.stdout)
    assert analysis["success"] is True and sorted(analysis["teams"]) == list(TEAMS)
    for team in report.teams:
        mine = analysis["teams"][team.team]
        assert mine["success"] is True and mine["agrees_with_run"] is True, mine["differences"]
        assert mine["sim_time_s"] == team.sim_time_s
        assert mine["obstacle_collisions"] == 0 and mine["wheel_limit_violations"] == 0
        assert mine["max_deviation_m"] == team.max_deviation_m
        assert (out / team.team / "analysis.json").is_file()
    info = subprocess.run(
        [sys.executable, "-m", "pushwatch", "info", str(tmp_path / "composed.mcap")],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert info.returncode == 0, info.stderr[-2000:]
    for name in TEAMS:
        assert f"team {name}: delivered at" in info.stdout


def test_two_teams_record_the_same_payloads_in_both_placements(run_id: str, tmp_path: Path) -> None:
    runs = {
        placement: placed_run(placement, "two_teams", run_id, tmp_path)
        for placement in ("processes", "composed")
    }
    (report_p, keys_p, _), (report_c, keys_c, _) = runs["processes"], runs["composed"]
    assert_both_delivered_safely(report_p)
    assert figures(report_p, VOLATILE) == figures(report_c, VOLATILE)
    assert sorted(keys_p) == sorted(keys_c)
    different = [key for key in sorted(keys_p) if keys_p[key] != keys_c[key]]
    assert different == [], f"payloads differ on {different}"
    assert_keys_per_team(keys_p)
    assert team_scenes(tmp_path / "processes.mcap") == team_scenes(tmp_path / "composed.mcap")
