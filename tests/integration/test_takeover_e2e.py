"""A robot lost for good, and its role taken over by a spare (issue 14), end to end over the bus.

Lockstep runs of real processes with shipped fault plans: the role auction (agents/roles, in
every agent by pushwatch/nodes/role_seat.py) re-awards the role of a robot killed for good
once its grace (4 s) is over, the winner's process changes shell (robot.py) and takes the
role over (takeover.py, watcher_takeover.py), the simulator carries the dead robot's body off,
and the team delivers. Every figure is read from the recording.
"""

from __future__ import annotations

import secrets
from collections import defaultdict
from pathlib import Path

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.scenario import load
from pushwatch.analysis.takeover import Takeover, takeover
from pushwatch.launch.report import RunReport
from tests.conftest import free_port
from tests.integration.runs import (
    recorded_messages,
    recorded_payloads,
    run,
    spec_for,
    wait_until_gone,
)

GRACE_TICKS = 40  # [roles] grace_s = 4 s at 10 Hz (the scenarios' default)
Messages = list[tuple[str, bytes]]


def delivered_run(
    scenario: str, plan: str, tmp_path: Path, **fields: object
) -> tuple[RunReport, Messages, Path, str]:
    run_id = f"takeover-{plan.replace('_', '-')}-{secrets.token_hex(3)}"
    path = tmp_path / f"{plan}.mcap"
    spec = spec_for(
        scenario, run_id, f"tcp/127.0.0.1:{free_port()}", faults=plan,
        recording_path=str(path), **fields,
    )  # fmt: skip
    result = run(spec)
    assert wait_until_gone(run_id) == [], "processes outlived the run"
    assert result.returncode == 0, result.stderr[-3000:]
    summary = result.summary
    assert summary.success is True, summary
    assert summary.obstacle_collisions == 0 and summary.wheel_limit_violations == 0, summary
    messages = [(key, msg.payload) for key, msg in recorded_messages(path, run_id)]
    return summary, messages, path, run_id


def events(messages: Messages, key: str, kind: str) -> list[m.Event]:
    decoded = (codec.decode(m.Event, p) for k, p in messages if k == key)
    return [e for e in decoded if e.kind == kind]


def renewals_by_tick(messages: Messages) -> dict[int, dict[str, set[str]]]:
    """tick → role → the robots that said they acted in it at that tick."""
    said: dict[int, dict[str, set[str]]] = defaultdict(lambda: defaultdict(set))
    for key, payload in messages:
        if key.endswith("/role/renewal"):
            renewal = codec.decode(m.RoleRenewal, payload)
            if renewal.role != "spare":
                said[renewal.header.tick][renewal.role].add(renewal.robot)
    return said


def assert_replaced_in_time(figures: Takeover, holder: str) -> None:
    assert figures.holder == holder, figures
    assert figures.loss_tick is not None and figures.award_tick is not None, figures
    # Its last renewal was of the tick before the kill: vacant after the grace, announced,
    # and awarded when the bids are in (two ticks later).
    assert GRACE_TICKS < figures.award_tick - figures.loss_tick <= GRACE_TICKS + 3, figures
    assert figures.taken_tick == figures.award_tick + 1, figures  # heard the tick after
    assert figures.at_work_tick is not None and figures.reformed_tick is not None, figures


def test_the_watchers_role_goes_to_the_spare_which_maps_again_and_the_team_delivers(
    tmp_path: Path,
) -> None:
    _, messages, _, _ = delivered_run("paper_static_spare", "spare_takes_watcher", tmp_path)
    figures = takeover(messages, "watcher", "watcher", 10, ("pusher_l", "pusher_r"))
    assert_replaced_in_time(figures, "spare_1")
    assert figures.at_work_tick is not None
    # Its perception carries no destination until it is at its station, then always one.
    shared = [codec.decode(m.Perception, p) for k, p in messages if k == "agent/spare_1/perception"]
    assert shared and shared[0].header.tick == figures.taken_tick
    before = [p for p in shared if p.header.tick < figures.at_work_tick]
    after = [p for p in shared if p.header.tick >= figures.at_work_tick]
    assert before and not any(p.destination_valid for p in before)
    assert after and all(p.destination_valid for p in after)
    assert any(p.obstacle_points for p in after)  # it mapped the obstacle again
    carried = events(messages, "events/sim", "robot_carried_off")
    assert [e.detail.split(":")[0] for e in carried] == ["watcher"]
    assert figures.mean_deviation_after_m is not None and figures.mean_deviation_after_m <= 0.005


def test_a_dead_pushers_role_goes_to_the_spare_which_docks_and_the_pair_reforms(
    tmp_path: Path,
) -> None:
    summary, messages, path, run_id = delivered_run(
        "paper_static_spare", "spare_takes_pusher", tmp_path
    )
    figures = takeover(messages, "pusher_r", "pusher_2", 10, ("pusher_l", "pusher_r"))
    assert_replaced_in_time(figures, "spare_1")
    assert figures.award_tick is not None and figures.reformed_tick is not None
    assert figures.at_work_tick is not None and figures.reformed_tick > figures.at_work_tick
    # The formation held from the vacancy until it re-formed: the left pusher stood still.
    held = [codec.decode(m.WheelCommand, p) for k, p in messages if k == "agent/pusher_l/cmd"]
    between = [c for c in held if figures.award_tick <= c.header.tick < figures.reformed_tick]
    assert between and all(c.phi_l_radps == c.phi_r_radps == 0.0 for c in between)
    # The dead robot was carried off when its role was awarded, in ground truth too.
    carried = events(messages, "events/sim", "robot_carried_off")
    assert [(e.header.tick, e.detail.split(":")[0]) for e in carried] == [
        (figures.award_tick, "pusher_r")
    ]
    truths = [codec.decode(m.GroundTruth, p) for k, p in messages if k == "truth/state"]
    assert all(t.carried_off == [] for t in truths if t.header.tick <= figures.award_tick)
    assert all(t.carried_off == ["pusher_r"] for t in truths if t.header.tick > figures.award_tick)
    assert figures.mean_deviation_after_m is not None and figures.mean_deviation_after_m <= 0.005
    # The same run in the composed placement: the same payloads, message for message.
    again = tmp_path / "composed"
    again.mkdir()
    _, _, path2, run_id2 = delivered_run(
        "paper_static_spare", "spare_takes_pusher", again, placement="composed"
    )
    assert recorded_payloads(path, run_id) == recorded_payloads(path2, run_id2)
    assert summary.sim_time_s < 180.0


def test_two_robots_lost_in_a_row_are_both_replaced_by_the_two_spares(tmp_path: Path) -> None:
    _, messages, _, _ = delivered_run("paper_static_two_spares", "two_deaths", tmp_path)
    watcher = takeover(messages, "watcher", "watcher", 10, ("pusher_l", "pusher_r"))
    assert_replaced_in_time(watcher, "spare_1")  # the nearer to the watcher's station
    assert watcher.loss_tick == 150
    pusher = takeover(
        [(k, p) for k, p in messages if not _first_kill(k, p)], "pusher_r", "pusher_2", 10,
        ("pusher_l", "pusher_r"),
    )  # fmt: skip
    assert_replaced_in_time(pusher, "spare_2")
    assert pusher.loss_tick == 250
    carried = events(messages, "events/sim", "robot_carried_off")
    assert [e.detail.split(":")[0] for e in carried] == ["watcher", "pusher_r"]


def _first_kill(key: str, payload: bytes) -> bool:
    """The watcher's kill, left out so that the pusher's loss is the first kill."""
    if key != "faults/sim":
        return False
    event = codec.decode(m.Event, payload)
    return event.kind == "fault_kill" and "watcher" in event.detail


def test_the_spare_killed_while_docking_loses_the_role_to_the_next_spare(tmp_path: Path) -> None:
    _, messages, _, _ = delivered_run("paper_static_two_spares", "spare_killed_docking", tmp_path)
    awarded = events(messages, "events/pusher_l", "role_awarded")
    # spare_1, killed at 300, silent for its grace: pusher_2 is vacant again and re-awarded.
    assert [(e.header.tick, e.detail) for e in awarded] == [
        (192, "pusher_2: pusher_2 to spare_1"),
        (342, "pusher_2: pusher_2 to spare_2"),
    ]
    assert events(messages, "events/spare_1", "docked") == []
    assert len(events(messages, "events/spare_2", "docked")) == 1
    carried = events(messages, "events/sim", "robot_carried_off")
    assert [e.detail.split(":")[0] for e in carried] == ["pusher_r", "spare_1"]


def test_after_a_partition_during_the_auction_one_robot_holds_each_role(tmp_path: Path) -> None:
    _, messages, _, _ = delivered_run("paper_static_two_spares", "partition_in_auction", tmp_path)
    said = renewals_by_tick(messages)
    heal = 210  # the partition of spare_1 ends at 21 s
    # Cut off, spare_1 awarded pusher_2 to itself while the others gave it to spare_2 ...
    both = [t for t in sorted(said) if len(said[t]["pusher_2"]) > 1]
    assert both and both[0] == 193
    # ... and one tick after the partition healed one claim stands (same award tick: the
    # lower id), the other holder stepped down.
    assert max(both) <= heal
    assert all(len(roles[r]) <= 1 for t, roles in said.items() if t > heal for r in roles)
    stepped = events(messages, "events/spare_2", "role_stepped_down")
    assert [e.header.tick for e in stepped] == [heal + 1]
    assert all(said[t]["pusher_2"] == {"spare_1"} for t in said if t > heal)
    assert load("paper_static_two_spares").roles.grace_s * 10 == GRACE_TICKS
