"""Issue 4 over the real bus: agents killed (and restarted) and frozen by a fault plan.

Levels that must deliver the box (README, Faults): a pusher killed and restarted 2 s later, a
pusher frozen for 1.5 s. Beyond them, with no spare (issue 14): the watcher killed for good —
the pushers go on with the last map while that is safe, then stop and say why; a pusher
killed for good — the run ends with a verdict that says why.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any, TypeVar

from agents.roles.auction import LISTEN_TICKS
from agents.strategy.degraded import final_stop_ticks
from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.scenario import load_agent_view
from pushwatch.launch.report import RunReport
from tests.integration.runs import (
    RunResult,
    figures,
    pushwatch,
    recorded_payloads,
    run,
    spec_for,
    wait_until_gone,
)

M = TypeVar("M", bound=m.Message)
PLANS = Path(__file__).resolve().parents[2] / "pushwatch" / "faults" / "plans"

VOLATILE = {
    "wall_time_s", "real_time_factor", "run_id", "startup_s", "peak_rss_mb", "cpu_s",
    "recording", "ticks_per_s", "stepping_s",
}  # fmt: skip


def faulted_run(
    plan: str, run_id: str, endpoint: str, recording: Path, scenario: str = "paper_static",
    **fields: Any,
) -> RunResult:  # fmt: skip
    spec = spec_for(
        scenario, run_id, endpoint, faults=plan, recording_path=str(recording), **fields
    )
    result = run(spec)
    assert wait_until_gone(run_id) == [], "processes outlived the run"
    return result


class Recorded:
    """A run's recording by key (relative to the run's prefix), payloads decoded on demand."""

    def __init__(self, path: Path, run_id: str) -> None:
        self.payloads: dict[str, list[bytes]] = defaultdict(list)
        self.payloads.update(recorded_payloads(path, run_id))

    def decoded(self, kind: type[M], key: str) -> list[M]:
        return [codec.decode(kind, p) for p in self.payloads[key]]

    def commands(self, robot: str) -> list[m.WheelCommand]:
        return self.decoded(m.WheelCommand, f"agent/{robot}/cmd")

    def events(self, key: str) -> list[m.Event]:
        return self.decoded(m.Event, key)


def assert_safe(result: RunResult) -> RunReport:
    assert result.returncode in (0, 1), result.stderr[-3000:]
    summary = result.summary
    assert summary.obstacle_collisions == 0, summary
    assert summary.wheel_limit_violations == 0, summary
    assert summary.deterministic is True, summary  # no lockstep deadline tripped
    return summary


def delivered(plan: str, run_id: str, endpoint: str, tmp_path: Path) -> Recorded:
    """A faulted run that must deliver the box safely; its recording."""
    recording = tmp_path / "run.mcap"
    result = faulted_run(plan, run_id, endpoint, recording)
    summary = assert_safe(result)
    assert result.returncode == 0 and summary.success is True, summary
    return Recorded(recording, run_id)


def moving(cmd: m.WheelCommand) -> bool:
    return cmd.phi_l_radps != 0.0 or cmd.phi_r_radps != 0.0


def test_a_pusher_killed_and_restarted_rejoins_and_the_box_is_delivered(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    rec = delivered("pusher_restart", run_id, endpoint, tmp_path)  # kill 10 s, back 12 s
    steps = [(e.kind, e.header.tick) for e in rec.events("faults/sim")]
    assert steps == [("fault_kill", 100), ("fault_restart", 120)]
    acks = rec.events("events/launcher")
    assert [a.kind for a in acks] == ["process_fault_done"] * 2
    # pusher_l says nothing while it is dead; its second life starts at the restart tick with
    # fresh sequence numbers.
    ticks = [c.header.tick for c in rec.commands("pusher_l")]
    assert not any(100 <= t < 120 for t in ticks)
    second_life = [c for c in rec.commands("pusher_l") if c.header.tick >= 120]
    assert second_life[0].header.tick == 120 and second_life[0].header.seq == 0
    assert not moving(second_life[0])  # its first tick: no history to act on
    # Fail safe while it is gone: the partner and the watcher hold still.
    for robot in ("pusher_r", "watcher"):
        held = [c for c in rec.commands(robot) if 100 <= c.header.tick < 120]
        assert len(held) == 20 and not any(moving(c) for c in held), robot
    # ...and both noticed it: one event each, at the tick the kill happened.
    for robot in ("pusher_r", "watcher"):
        lost = [e for e in rec.events(f"events/{robot}") if e.kind == "peer_lost"]
        assert [(e.header.tick, e.detail.split()[0]) for e in lost] == [(100, "pusher_l")]
    # Together again: the formation moves on after the restart.
    after = [c for c in rec.commands("pusher_r") if c.header.tick > 121]
    assert any(moving(c) for c in after)


def _kinds(rec: Recorded, robot: str, *kinds: str) -> list[tuple[str, int, str]]:
    return [
        (e.kind, e.header.tick, e.detail) for e in rec.events(f"events/{robot}") if e.kind in kinds
    ]


def test_the_watcher_killed_for_good_with_no_spare_the_pushers_go_on_while_safe(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    """No spare (paper_static): the pushers stop when the perception goes stale, and once the
    watcher role is unfilled (grace: 4 s) they go on with the last map (degraded.py) until the
    way ahead leaves what the watcher last saw; then they stop for good and say why, and the
    run ends there (not at the time limit) with a verdict saying so."""
    recording = tmp_path / "run.mcap"
    result = faulted_run("watcher_killed", run_id, endpoint, recording)  # kill at 15 s
    summary = assert_safe(result)
    assert result.returncode == 1 and summary.success is False
    assert summary.reason.startswith("the pushers stopped for good (watcher lost for good): ")
    rec = Recorded(recording, run_id)
    assert [(e.kind, e.header.tick) for e in rec.events("faults/sim")] == [("fault_kill", 150)]
    assert not [c for c in rec.commands("watcher") if c.header.tick >= 150]
    view = load_agent_view("paper_static")
    unfilled_from = 150 + round(view.roles.grace_s * view.sim.control_hz)  # its last renewal: 149
    kinds = ("degraded_go", "formation_stalled")
    said = {robot: _kinds(rec, robot, *kinds) for robot in ("pusher_l", "pusher_r")}
    # Both decide alike, at the same ticks: go on at the first unfilled tick, stop later.
    assert [(k, t) for k, t, _ in said["pusher_l"]] == [(k, t) for k, t, _ in said["pusher_r"]]
    (go, go_tick, _), (stop, stop_tick, why) = said["pusher_l"]
    assert (go, go_tick) == ("degraded_go", unfilled_from)
    assert stop == "formation_stalled" and stop_tick > go_tick
    assert "no watcher, no spare" in why and "not mapped" in why
    assert summary.stall is not None and summary.stall.reason == why
    assert "stalled" in result.stderr and "not mapped" in result.stderr  # the human summary
    # Stopped for good once the stop has held FINAL_STOP_S: both say so, the run ends there.
    final = final_stop_ticks(view.sim.control_hz)
    for robot in ("pusher_l", "pusher_r"):
        assert _kinds(rec, robot, "stopped_for_good") == [
            ("stopped_for_good", stop_tick + final - 1, why)
        ]
    end_tick = stop_tick + final - 1
    assert summary.reason.endswith(why) and summary.ticks == end_tick
    assert ("team_stopped", end_tick) in [(e.kind, e.header.tick) for e in rec.events("events/sim")]
    assert summary.reason in result.stderr  # the human summary's verdict line
    stale = view.strategy.perception_stale_ticks
    truth = {t.header.tick: t for t in rec.decoded(m.GroundTruth, "truth/state")}
    for robot in ("pusher_l", "pusher_r"):
        cmds = rec.commands(robot)
        # Stopped from the stale limit until the role is unfilled, moving after, stopped for good.
        assert not any(moving(c) for c in cmds if 150 + stale + 1 <= c.header.tick < go_tick)
        assert any(moving(c) for c in cmds if go_tick <= c.header.tick < stop_tick), robot
        late = [c for c in cmds if c.header.tick >= stop_tick + 1]
        assert late and not any(moving(c) for c in late), robot
    # The box went on towards the truck with the last map, then stays where they left it.
    before, after = truth[go_tick].distance_to_goal_m, truth[stop_tick].distance_to_goal_m
    assert after < before - 1.0, (before, after)
    settled = [t.box for tick, t in truth.items() if tick >= stop_tick + 3]
    assert len(settled) >= 5
    assert max(abs(b.x_m - settled[0].x_m) + abs(b.y_m - settled[0].y_m) for b in settled) < 1e-3


CUT_SPARE = """
description = "the watcher killed for good at 15 s; the spare cut off from 15.5 s to 45 s"

[[rule]]
name = "watcher_death"
kill = { process = "watcher", at_s = 15.0 }

[[rule]]
name = "spare_cut"
start_s = 15.5
end_s = 45.0
partition = { process = "spare_1" }
"""


def test_a_stop_for_good_does_not_end_the_run_while_a_cut_off_spare_may_come_back(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    """paper_static_spare, the spare behind a cut link: the watcher role is unfilled (the spare
    is silent), the pushers go on with the last map and stop for good as with no spare at all
    — but the spare has not ended, so the run goes on; back at 45 s, it takes the watcher role
    and the team delivers."""
    plan = tmp_path / "cut_spare.toml"
    plan.write_text(CUT_SPARE)
    recording = tmp_path / "run.mcap"
    result = faulted_run(str(plan), run_id, endpoint, recording, scenario="paper_static_spare")
    summary = assert_safe(result)
    assert result.returncode == 0 and summary.success is True, summary.reason
    rec = Recorded(recording, run_id)
    finals = {r: _kinds(rec, r, "stopped_for_good") for r in ("pusher_l", "pusher_r")}
    assert all(len(said) == 1 for said in finals.values()), finals
    ((_, final_tick, _),) = finals["pusher_l"]
    assert final_tick < 450  # announced while the spare was still cut off
    assert "team_stopped" not in [e.kind for e in rec.events("events/sim")]
    assert summary.stall is not None and "not mapped" in summary.stall.reason
    assert summary.ticks is not None and summary.ticks > 450  # delivered after the spare is back


def test_a_pusher_killed_for_good_with_no_spare_ends_the_run_saying_why(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    """No spare (paper_static): once pusher_2 is unfilled the box cannot move; the run ends
    there with a verdict naming the role and the lost robot, not at the time limit."""
    recording = tmp_path / "run.mcap"
    result = faulted_run("pusher_killed", run_id, endpoint, recording)  # pusher_r at 15 s
    summary = assert_safe(result)
    assert result.returncode == 1 and summary.success is False
    assert summary.reason.startswith("no pusher for pusher_2: pusher_r lost for good"), summary
    assert "no spare" in summary.reason
    assert summary.reason in result.stderr  # the human summary's verdict line
    view = load_agent_view("paper_static")
    unfilled_from = 150 + round(view.roles.grace_s * view.sim.control_hz)
    assert summary.ticks == unfilled_from
    rec = Recorded(recording, run_id)
    ended = [(e.kind, e.header.tick) for e in rec.events("events/sim")]
    assert ("team_cannot_push", unfilled_from) in ended
    held = _kinds(rec, "pusher_l", "formation_held")
    assert held and "pusher_2 vacant" in held[0][2]
    assert not any(moving(c) for c in rec.commands("pusher_l") if c.header.tick > 160)


def test_a_frozen_pusher_misses_its_ticks_and_the_team_resumes(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    rec = delivered("pusher_freeze", run_id, endpoint, tmp_path)  # 12 s, for 1.5 s
    events = rec.events("faults/sim")
    steps = [(e.kind, e.header.tick) for e in events if e.kind != "fault_frozen"]
    assert steps == [("fault_freeze", 120), ("fault_resume", 135)]
    # After SIGCONT it caught up on the frozen ticks; what it said about them reached nobody
    # (each loss is an event of the receiver), and the recorder has it all.
    for receiver in ("sim", "pusher_l"):
        lost = [e for e in rec.events(f"faults/{receiver}") if e.kind == "fault_frozen"]
        assert lost and all(120 <= e.header.tick < 135 for e in lost), receiver
        assert all("from pusher_r" in e.detail for e in lost), receiver
    late = [c.header.tick for c in rec.commands("pusher_r") if 120 <= c.header.tick < 135]
    assert late == list(range(120, 135))
    frozen = rec.commands("pusher_r")
    assert not any(moving(c) for c in frozen if 120 <= c.header.tick < 135)
    assert any(moving(c) for c in frozen if c.header.tick >= 135)


def test_the_same_kill_and_restart_give_the_same_run_and_the_same_payloads(
    run_id: str, tmp_path: Path
) -> None:
    from tests.conftest import free_port

    runs = []
    for i in range(2):
        rid = f"{run_id}{i}"
        path = tmp_path / f"r{i}.mcap"
        result = faulted_run("pusher_restart", rid, f"tcp/127.0.0.1:{free_port()}", path)
        assert result.returncode == 0, result.stderr[-3000:]
        runs.append((figures(result.summary, VOLATILE), dict(Recorded(path, rid).payloads)))
    assert runs[0][0] == runs[1][0]
    assert runs[0][1].keys() == runs[1][1].keys()
    for key in runs[0][1]:
        assert runs[0][1][key] == runs[1][1][key], key


def test_in_realtime_a_killed_pusher_is_restarted_and_the_box_still_arrives(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    """Realtime: nothing waits for the launcher; the restarted pusher joins whatever tick it
    first sees (its interpreter takes a while) and the pair forms again from there."""
    recording = tmp_path / "run.mcap"
    result = faulted_run("pusher_restart", run_id, endpoint, recording, clock="realtime", rate=4.0)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = result.summary
    assert summary.success is True and summary.clock == "realtime", summary
    assert summary.obstacle_collisions == 0 and summary.wheel_limit_violations == 0
    rec = Recorded(recording, run_id)
    assert [e.kind for e in rec.events("faults/sim")] == ["fault_kill", "fault_restart"]
    second_life = [c for c in rec.commands("pusher_l") if c.header.seq == 0]
    assert len(second_life) == 2 and second_life[1].header.tick >= 120  # started again


def test_a_restarted_watcher_maps_again_and_the_pushers_never_wait_for_its_lost_ticks(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    rec = delivered("watcher_restart", run_id, endpoint, tmp_path)  # kill 10 s, back 12 s
    perceptions = rec.decoded(m.Perception, "agent/watcher/perception")
    ticks = [p.header.tick for p in perceptions]
    assert not any(100 <= t < 120 for t in ticks)
    restarted = [p for p in perceptions if p.header.seq == 0]
    # Two lives; the second back at 120 listens LISTEN_TICKS for a renewal of its role by
    # another robot (agents/roles), hears none, and takes it: only then it shares again.
    assert [p.header.tick for p in restarted] == [0, 120 + LISTEN_TICKS]
    taken = [e for e in rec.events("events/watcher") if e.kind == "role_taken"]
    assert [(e.header.tick, e.detail.split(":")[0]) for e in taken] == [
        (120 + LISTEN_TICKS, "watcher")
    ]
    # The pushers went on with the last perception (2 s is within perception_stale_ticks):
    # every tick of the outage has its command, so nobody waited for what was never sent.
    for robot in ("pusher_l", "pusher_r"):
        outage = [c for c in rec.commands(robot) if 100 <= c.header.tick <= 121]
        assert [c.header.tick for c in outage] == list(range(100, 122)), robot
        assert any(moving(c) for c in outage), robot


def test_the_simulators_fault_events_are_one_gap_free_sequence(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    """faults/sim carries the plan's kill/restart steps (the simulator's own outbox) and the
    commands its fault layer dropped (another outbox of the same bus): one seq 0, 1, 2, ...
    for both, so `pushwatch info` shows no gap where nothing was lost (it showed two runs of
    seq from 0 as gaps)."""
    plan = tmp_path / "kill_and_loss.toml"
    plan.write_text(
        (PLANS / "command_loss.toml").read_text()
        + "\n"
        + (PLANS / "pusher_restart.toml").read_text().replace("description =", "# was:", 1)
    )
    rec = delivered(str(plan), run_id, endpoint, tmp_path)
    events = rec.events("faults/sim")
    kinds = {e.kind for e in events}
    assert {"fault_kill", "fault_restart", "fault_drop"} <= kinds, kinds
    assert [e.header.seq for e in events] == list(range(len(events)))
    info = json.loads(pushwatch("info", str(tmp_path / "run.mcap"), "--json").stdout)
    channel = next(c for c in info["channels"] if c["topic"] == "/faults/sim")
    assert channel["gaps"] == [] and channel["missing"] == 0, channel
