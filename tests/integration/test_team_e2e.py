"""Issue 14 over the real bus: the processes run the scenario's team, not a fixed three.

``paper_static_spare`` is paper_static with a fourth robot, a spare parked behind the start. It
holds no role, so it only waits (wheels 0) and answers every tick; the three others must do
exactly what they do in paper_static, message for message. The spare is a process like the
others: the same payloads in either placement, killed and restarted by a fault plan that
names it, its channels in the recording, `pushwatch info`, `resim` and `analyze`.
"""

from __future__ import annotations

import json
import secrets
from collections.abc import Iterator
from pathlib import Path

import msgspec
import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from pushwatch.launch.report import RunReport
from tests.conftest import free_port
from tests.integration.runs import pushwatch, recorded_payloads, run, spec_for, wait_until_gone

SPARE = "spare_1"
ORIGINALS = ("watcher", "pusher_l", "pusher_r")
Payloads = dict[str, list[bytes]]

# Kill the spare at 3 s and start it again 2 s later; lose a third of its own poses meanwhile.
SPARE_PLAN = """
[[rule]]
name = "spare_down"
kill = { process = "spare_1", at_s = 3.0, restart_after_s = 2.0 }

[[rule]]
name = "spare_blind"
keys = ["sim/spare_1/pose"]
receivers = ["spare_1"]
start_s = 1.0
end_s = 8.0
drop = { probability = 0.3 }
"""


def recorded_run(
    scenario: str, tmp_path: Path, tag: str, **fields: object
) -> tuple[RunReport, Payloads, Path]:
    run_id = f"team-{tag}-{secrets.token_hex(3)}"
    path = tmp_path / f"{tag}.mcap"
    spec = spec_for(
        scenario, run_id, f"tcp/127.0.0.1:{free_port()}", recording_path=str(path), **fields
    )
    result = run(spec)
    assert wait_until_gone(run_id) == [], "processes outlived the run"
    assert result.returncode == 0, result.stderr[-3000:]
    return result.summary, recorded_payloads(path, run_id), path


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("team")


@pytest.fixture(scope="module")
def paper_static(folder: Path) -> Iterator[tuple[RunReport, Payloads, Path]]:
    yield recorded_run("paper_static", folder, "reference", placement="composed")


@pytest.fixture(scope="module")
def with_spare(folder: Path) -> Iterator[tuple[RunReport, Payloads, Path]]:
    yield recorded_run("paper_static_spare", folder, "spare", placement="processes")


def without_spare(truth: bytes) -> m.GroundTruth:
    state = codec.decode(m.GroundTruth, truth)
    return msgspec.structs.replace(state, robots=[r for r in state.robots if r.name != SPARE])


def test_the_spare_only_waits_and_the_others_do_what_they_do_without_it(
    paper_static: tuple[RunReport, Payloads, Path], with_spare: tuple[RunReport, Payloads, Path]
) -> None:
    reference, before, _ = paper_static
    report, after, _ = with_spare
    assert report.success and report.ticks == reference.ticks
    assert report.mean_deviation_m == reference.mean_deviation_m
    assert (report.obstacle_collisions, report.wheel_limit_violations) == (0, 0)
    # Every key of the three robots and the clock: the same bytes. What differs only names
    # the scenario (the verdict, run_started, the world) or lists the spare (the truth).
    named = {"truth/summary", "events/sim", "truth/world", "truth/state"}
    shared = sorted(k for k in before if k not in named)
    assert all(k in after for k in shared)
    assert [k for k in shared if before[k] != after[k]] == []
    assert any(k.startswith("agent/pusher_l/") for k in shared)
    [world_before], [world_after] = before["truth/world"], after["truth/world"]
    world = codec.decode(m.WorldDescription, world_after)
    assert world.scenario == "paper_static_spare"
    assert [t.id for t in world.team] == ["watcher", "pusher_l", "pusher_r", SPARE]
    team = [t for t in world.team if t.id != SPARE]  # the world names the team: the spare too
    renamed = msgspec.structs.replace(world, scenario="paper_static", team=team)
    assert renamed == codec.decode(m.WorldDescription, world_before)
    truths = [without_spare(p) for p in after["truth/state"]]
    assert truths == [codec.decode(m.GroundTruth, p) for p in before["truth/state"]]
    # The spare: one zero command and one state per tick, and it never moved.
    commands = [codec.decode(m.WheelCommand, p) for p in after[f"agent/{SPARE}/cmd"]]
    assert report.ticks is not None
    assert [c.header.tick for c in commands] == list(range(report.ticks + 1))
    assert all((c.phi_l_radps, c.phi_r_radps) == (0.0, 0.0) for c in commands)
    states = [codec.decode(m.AgentState, p) for p in after[f"agent/{SPARE}/state"]]
    assert {s.mode for s in states} == {"spare"} and all(s.has_pose for s in states)
    poses = {
        (r.pose.x_m, r.pose.y_m)
        for p in after["truth/state"]
        for r in codec.decode(m.GroundTruth, p).robots
        if r.name == SPARE
    }
    assert poses == {(-3.0, 0.0)}
    # Its sensors follow its capabilities (watch and push): all four of its keys.
    assert {f"sim/{SPARE}/{s}" for s in ("pose", "lidar", "target", "box")} <= set(after)


def test_a_team_with_a_spare_records_the_same_payloads_in_either_placement(
    folder: Path, with_spare: tuple[RunReport, Payloads, Path]
) -> None:
    processes, in_processes, _ = with_spare
    composed, in_one, _ = recorded_run(
        "paper_static_spare", folder, "composed", placement="composed"
    )
    assert composed.success and composed.ticks == processes.ticks
    assert sorted(in_one) == sorted(in_processes)
    assert [k for k in in_one if in_one[k] != in_processes[k]] == []


def test_the_spare_killed_and_restarted_by_a_plan_naming_it_leaves_the_others_alone(
    tmp_path: Path, paper_static: tuple[RunReport, Payloads, Path]
) -> None:
    plan = tmp_path / "spare_down.toml"
    plan.write_text(SPARE_PLAN, encoding="utf-8")
    reference, before, _ = paper_static
    report, after, _ = recorded_run(
        "paper_static_spare", tmp_path, "spare-down", placement="composed", faults=str(plan)
    )
    assert report.success and report.deterministic and report.ticks == reference.ticks
    steps = [codec.decode(m.Event, p) for p in after["faults/sim"]]
    assert [(e.kind, e.detail) for e in steps if e.kind in ("fault_kill", "fault_restart")] == [
        ("fault_kill", "spare_down: kill spare_1 at 3 s"),
        ("fault_restart", "spare_down: restart spare_1 at 5 s"),
    ]
    # Every other agent saw it go and come back, at the very ticks the simulator held.
    for robot in ORIGINALS:
        seen = [codec.decode(m.Event, p) for p in after[f"events/{robot}"]]
        noticed = [(e.kind, e.header.tick) for e in seen if e.detail.startswith(SPARE)]
        assert noticed[:2] == [("peer_lost", 30), ("peer_back", 50)], noticed
    # The spare's drops were its own: the three others' commands and states are paper_static's.
    for robot in ORIGINALS:
        for what in ("cmd", "state"):
            key = f"agent/{robot}/{what}"
            assert after[key] == before[key], key
    # Its new life answers from its first tick back, wheels 0; some of its poses were lost.
    lost = [codec.decode(m.Event, p) for p in after.get(f"faults/{SPARE}", [])]
    assert any(e.kind == "fault_drop" and e.detail.startswith("spare_blind: ") for e in lost)
    commands = [codec.decode(m.WheelCommand, p) for p in after[f"agent/{SPARE}/cmd"]]
    ticks = [c.header.tick for c in commands]
    assert ticks[:30] == list(range(30)) and 50 in ticks and 40 not in ticks
    assert all((c.phi_l_radps, c.phi_r_radps) == (0.0, 0.0) for c in commands)


def test_info_resim_and_analyze_read_the_spare_like_any_robot(
    tmp_path: Path, with_spare: tuple[RunReport, Payloads, Path]
) -> None:
    report, _, path = with_spare
    info = pushwatch("info", str(path), "--json")
    assert info.returncode == 0, info.stderr[-2000:]
    topics = {c["topic"] for c in json.loads(info.stdout)["channels"]}
    assert {f"/agent/{SPARE}/cmd", f"/agent/{SPARE}/state", f"/sim/{SPARE}/pose"} <= topics
    again = pushwatch("resim", str(path))
    assert again.returncode == 0 and "reproduced exactly" in again.stdout, again.stdout
    out = tmp_path / "analysis"
    figures = pushwatch("analyze", str(path), "--out", str(out), "--json", "--no-animation")
    assert figures.returncode == 0, figures.stderr[-2000:]
    found = json.loads(figures.stdout.strip().splitlines()[-1])
    assert found["path_length_m"][SPARE] == 0.0
    assert found["mean_deviation_m"] == pytest.approx(report.mean_deviation_m)
    layout = json.loads((out / "foxglove-layout.json").read_text())
    assert f"/agent/{SPARE}/cmd" in json.dumps(layout)
