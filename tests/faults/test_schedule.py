"""Process faults as the launcher's schedule in simulation time."""

from __future__ import annotations

from pushwatch.faults import (
    ProcessFault,
    ProcessStep,
    ProcessTimeline,
    load,
    process_faults,
    process_steps,
)
from tests.faults.helpers import plan

PLAN = plan(
    """
[[rule]]
name = "hang"
freeze = { process = "pusher_r", at_s = 20, for_s = 1.5 }

[[rule]]
name = "crash"
kill = { process = "pusher_l", at_s = 10, restart_after_s = 2 }

[[rule]]
name = "death"
kill = { process = "watcher", at_s = 15 }

[[rule]]
name = "crash_again"
kill = { process = "pusher_l", at_s = 12, restart_after_s = 1 }

[[rule]]
name = "loss"
keys = ["**"]
drop = { probability = 0.1 }
"""
)


def test_process_faults_in_time_order() -> None:
    assert process_faults(PLAN) == [
        ProcessFault(10.0, "pusher_l", "kill", 12.0, "crash"),
        ProcessFault(12.0, "pusher_l", "kill", 13.0, "crash_again"),
        ProcessFault(15.0, "watcher", "kill", None, "death"),
        ProcessFault(20.0, "pusher_r", "freeze", 21.5, "hang"),
    ]
    assert process_faults(load("perception_loss_10")) == []


def test_steps_end_one_fault_before_the_next_starts_at_the_same_instant() -> None:
    ops = [(s.at_s, s.process, s.op) for s in process_steps(process_faults(PLAN))]
    assert ops == [
        (10.0, "pusher_l", "kill"),
        (12.0, "pusher_l", "restart"),
        (12.0, "pusher_l", "kill"),
        (13.0, "pusher_l", "restart"),
        (15.0, "watcher", "kill"),
        (20.0, "pusher_r", "freeze"),
        (21.5, "pusher_r", "resume"),
    ]


def test_timeline_hands_out_each_step_once() -> None:
    timeline = ProcessTimeline(PLAN)
    assert timeline.due(9.9) == [] and timeline.next_at_s == 10.0
    assert [s.op for s in timeline.due(12.0)] == ["kill", "restart", "kill"]
    assert timeline.due(12.0) == []
    assert [(s.process, s.op) for s in timeline.due(100.0)] == [
        ("pusher_l", "restart"),
        ("watcher", "kill"),
        ("pusher_r", "freeze"),
        ("pusher_r", "resume"),
    ]
    assert timeline.remaining == [] and timeline.next_at_s is None


def test_details_for_the_events() -> None:
    kill, _again, death, hang = process_faults(PLAN)
    assert kill.detail == "crash: kill pusher_l at 10 s, restart at 12 s"
    assert death.detail == "death: kill watcher at 15 s, for good"
    assert hang.detail == "hang: freeze pusher_r from 20 s to 21.5 s"
    step = ProcessStep(21.5, "pusher_r", "resume", "hang")
    assert step.event_kind == "fault_resume" and step.detail == "hang: resume pusher_r at 21.5 s"


def test_cut_off_names_who_a_partition_keeps_from_the_receiver_while_it_lasts() -> None:
    timeline = ProcessTimeline(load("watcher_killed_in_cut"))
    team = ("sim", "recorder", "watcher", "pusher_l", "pusher_r", "spare_1")
    assert timeline.cut_off("sim", team, 13.9) == set()
    assert timeline.cut_off("sim", team, 14.0) == {"spare_1"}
    assert timeline.cut_off("sim", team, 17.9) == {"spare_1"}
    assert timeline.cut_off("sim", team, 18.0) == set()  # [start, end): healed
    assert timeline.cut_off("spare_1", team, 15.0) == {"sim", "pusher_l", "pusher_r"}
