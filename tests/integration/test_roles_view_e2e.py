"""Roles over time on a real recording (issue 14, item 7): spare_takes_pusher in
paper_static_spare, both placements. The Foxglove scene labels each robot with its role, shows
the auction and the hand-over, and is the same bytes in either placement; `pushwatch analyze`
prints and writes the roles timeline from the recorded ``agent/*/role/*`` keys."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import msgspec

from tests.conftest import free_port
from tests.integration.runs import recorded_scenes, run, spec_for, wait_until_gone

SCENARIO, PLAN = "paper_static_spare", "spare_takes_pusher"


def _record(placement: str, run_id: str, tmp_path: Path) -> Path:
    path = tmp_path / f"{placement}.mcap"
    rid = f"{run_id}-{placement}"
    spec = spec_for(
        SCENARIO, rid, f"tcp/127.0.0.1:{free_port()}", placement=placement, faults=PLAN,
        recording_path=str(path),
    )  # fmt: skip
    result = run(spec)
    assert wait_until_gone(rid) == [], "processes outlived the run"
    assert result.returncode == 0 and result.summary.success, result.stderr[-3000:]
    return path


def _labels_and_roles(scene: bytes) -> tuple[float, dict[str, str], list[str]]:
    entities = msgspec.json.decode(scene)["entities"]
    stamp = entities[0]["timestamp"]
    t = stamp["sec"] + stamp["nsec"] / 1e9
    labels = {e["id"][6:]: e["texts"][0]["text"] for e in entities if e["id"].startswith("robot/")}
    roles = [x["text"] for e in entities if e["id"] == "roles" for x in e["texts"]]
    return t, labels, roles


def test_roles_over_time_in_the_scene_and_the_analysis(run_id: str, tmp_path: Path) -> None:
    processes = _record("processes", run_id, tmp_path)
    composed = _record("composed", run_id, tmp_path)
    scenes = recorded_scenes(processes)
    assert len(scenes) > 100 and scenes == recorded_scenes(composed)

    shown = [_labels_and_roles(s) for s in scenes]
    assert shown[0][1]["spare_1"] == "spare_1"  # tick 0: no renewal before it
    shown = shown[1:]
    spare_roles = [labels["spare_1"].split(" · ")[1].split(" ")[0] for _, labels, _ in shown]
    first_pusher = spare_roles.index("pusher_2")
    assert set(spare_roles[:first_pusher]) == {"spare"}
    assert set(spare_roles[first_pusher:]) == {"pusher_2"}
    auctions = [t for t, _, roles in shown if any("pusher_2 vacant · auction" in r for r in roles)]
    awards = [t for t, _, roles in shown if "pusher_2 → spare_1" in " ".join(roles)]
    assert auctions and awards and max(auctions) < min(awards) <= shown[first_pusher][0]
    assert 19.0 <= min(auctions) <= 19.3  # killed at 15 s, vacant after the 4 s grace
    dead = [labels["pusher_r"] for t, labels, _ in shown if t > 16.0]
    assert dead and all("silent since 14.9 s" in label for label in dead)

    out = tmp_path / "analysis"
    done = subprocess.run(
        [sys.executable, "-m", "pushwatch", "analyze", str(processes), "--out", str(out),
         "--json", "--no-animation"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    roles = json.loads(done.stdout)["roles"]
    assert [(h["role"], h["before"], h["after"]) for h in roles["hand_overs"]] == [
        ("pusher_2", "pusher_r", "spare_1")
    ]
    hand_over = roles["hand_overs"][0]
    assert hand_over["acting_tick"] == hand_over["award_tick"] + 1
    held = {(t["robot"], t["role"]) for t in roles["tenures"]}
    assert held == {("watcher", "watcher"), ("pusher_l", "pusher_1"), ("pusher_r", "pusher_2"),
                    ("spare_1", "pusher_2")}  # fmt: skip
    pusher_r = next(t for t in roles["tenures"] if t["robot"] == "pusher_r")
    assert pusher_r["to_tick"] == 149  # its last renewal: the tick before the kill
    assert [a["grants"] for a in roles["awards"]] == [[["pusher_2", "spare_1"]]]
    assert json.loads((out / "analysis.json").read_text())["roles"] == roles
    assert str(out / "roles.png") in json.loads(done.stdout)["figures"]
    human = subprocess.run(
        [sys.executable, "-m", "pushwatch", "analyze", str(processes), "--out", str(out),
         "--no-animation"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert "roles over time" in human.stdout
    assert "hand-over of pusher_2: pusher_r → spare_1" in human.stdout
