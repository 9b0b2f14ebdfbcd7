"""`pushwatch hunt` end to end, on warm workers: a small hunt and its resumption, and the
weakened team whose known failure the hunt must find, shrink and reproduce from repro.sh."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

from pushwatch.nodes.test_only import WEAKEN_ENV
from tests.integration.runs import RunResult, pushwatch

DATA = Path(__file__).parent / "data"
HUNT_TIMEOUT_S = 600


def hunt(
    out: Path, *argv: str, weakened: str | None = None, scenario: str = "paper_static"
) -> RunResult:
    env = {WEAKEN_ENV: weakened} if weakened else {}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # the hunt and its warm workers inherit it
    try:
        return pushwatch(
            "hunt", scenario, "--jobs", "2", "--out", str(out), "--no-progress", "--json",
            *argv, timeout_s=HUNT_TIMEOUT_S,
        )  # fmt: skip
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def test_a_small_hunt_on_drawn_worlds_reports_and_resumes_where_it_stopped(tmp_path: Path) -> None:
    out = tmp_path / "hunt"
    first = hunt(out, "--runs", "2", "--worlds", "--check-every", "2")
    assert first.returncode in (0, 1), first.stderr[-2000:]
    doc = json.loads(first.stdout.strip().splitlines()[-1])
    assert doc["runs"] == 2 and doc["worlds"] is True and doc["determinism_checked"] == 1
    assert (out / "report.png").stat().st_size > 0 and (out / "cases/00000/world.toml").exists()
    lines = (out / "results.jsonl").read_bytes().splitlines()
    assert sorted(json.loads(line)["index"] for line in lines) == [0, 1]  # as they finished
    for line in lines:  # every case ran to a verdict
        assert json.loads(line)["report"]["ticks"] is not None
    # Asked for one case more, the same hunt runs only that one.
    more = hunt(out, "--runs", "3", "--worlds", "--check-every", "2")
    assert more.returncode in (0, 1), more.stderr[-2000:]
    after = (out / "results.jsonl").read_bytes().splitlines()
    assert after[:2] == lines and json.loads(after[2])["index"] == 2
    # Another seed is another hunt: refused in the same folder.
    other = hunt(out, "--runs", "3", "--worlds", "--seed", "5")
    assert other.returncode == 2 and "holds another hunt (differs in seed)" in other.stderr


def test_the_hunt_finds_and_shrinks_the_weakened_teams_known_failure(tmp_path: Path) -> None:
    space = str(DATA / "lose_the_box.toml")
    # Seed 2's case 0 draws the perception loss and a duplication of the pushers' states.
    args = ("--runs", "1", "--seed", "2", "--space", space, "--shrink-budget", "8")
    # Both fail safes off: since the pushers agree on a perception both hold, near-total loss
    # only stops them; deciding each from its own newest (as before) lets the box slip away.
    # And without re-centring (the default since issue 12): it alone keeps the box in the
    # grip, so the weakened team of today's paper_static never loses it (the scenario file says).
    world = str(DATA / "paper_static_no_recentre.toml")
    weak = hunt(tmp_path / "weak", *args, weakened="box_lost,agreement", scenario=world)
    assert weak.returncode == 1, weak.stderr[-2000:]
    doc = json.loads(weak.stdout.strip().splitlines()[-1])
    kept = [f for f in doc["failures"] if f["invariant"] == "drove_without_box"]
    assert kept, doc["failures"]
    failure = kept[0]
    assert failure["still_fails"] and failure["deterministic_reproduction"]
    # Shrunk: the harmless duplication is gone, the perception loss is what it takes.
    assert failure["rules_drawn"] == 2 and failure["rules_left"] == 1
    folder = tmp_path / "weak" / "failures" / failure["id"]
    plan = (folder / "plan.toml").read_text()
    assert 'keys = ["agent/watcher/perception"]' in plan and "duplicate" not in plan
    # repro.sh reproduces it bit for bit.
    repro = subprocess.run(
        ["sh", str(folder / "repro.sh")], capture_output=True, text=True, timeout=HUNT_TIMEOUT_S,
        stdin=subprocess.DEVNULL,
    )  # fmt: skip
    assert repro.returncode == 0, repro.stderr[-2000:]
    assert "reproduced: drove_without_box fails again, every payload as recorded" in repro.stdout
    # The same cases with the fail safe in place: the team stops instead.
    safe = hunt(tmp_path / "safe", *args, scenario=world)
    assert safe.returncode in (0, 1), safe.stderr[-2000:]
    outcomes = [
        json.loads(line) for line in (tmp_path / "safe/results.jsonl").read_text().splitlines()
    ]
    assert len(outcomes) == 1
    assert all(v["name"] != "drove_without_box" for o in outcomes for v in o["violations"])
