"""The restart policy, a pure function: (policy, this exit, the exits before) -> restart or end."""

from __future__ import annotations

import pytest

from bus_schemas.keys import ROBOTS
from pushwatch.launch.restart_policy import (
    LIMITS,
    Exit,
    GiveUp,
    Limits,
    Restart,
    agents_of,
    decide,
    describe,
    how_it_ended,
    restart_argv,
    signal_name,
)
from pushwatch.launch.supervision import Supervisor

SIGKILL, SIGSEGV = -9, -11


def killed(process: str = "pusher_l", wall_s: float = 100.0, sim_s: float = 8.6) -> Exit:
    return Exit(process, SIGKILL, wall_s, sim_s)


def test_on_failure_restarts_a_killed_or_crashed_agent_after_a_small_delay() -> None:
    for robot in ("watcher", "pusher_l", "pusher_r"):
        for code in (SIGKILL, SIGSEGV, 1, 3):
            decision = decide("on-failure", Exit(robot, code, 5.0, 1.0), [], agents=ROBOTS)
            assert decision == Restart(LIMITS.delay_s), (robot, code)
    assert 0 < LIMITS.delay_s <= 1.0


def test_never_ends_the_run_naming_the_process_the_signal_and_the_time() -> None:
    decision = decide("never", killed(), [], agents=ROBOTS)
    assert isinstance(decision, GiveUp)
    assert decision.reason.startswith("pusher_l killed by SIGKILL at sim 8.6 s")


@pytest.mark.parametrize(
    ("exit_", "why"),
    [
        (Exit("sim", SIGKILL, 1.0, 3.0), "sim killed by SIGKILL at sim 3.0 s: only agents"),
        (Exit("recorder", 1, 1.0, 3.0), "recorder exited with code 1 at sim 3.0 s: only agents"),
        (Exit("watcher", 0, 1.0, 3.0), "stopped on purpose"),  # SIGTERM: an agent's clean stop
        (Exit("pusher_r", 2, 1.0, 3.0), "bad input or no bus"),
    ],
)
def test_on_failure_does_not_restart_what_a_restart_cannot_mend(exit_: Exit, why: str) -> None:
    decision = decide("on-failure", exit_, [], agents=ROBOTS)
    assert isinstance(decision, GiveUp) and why in decision.reason, decision


def test_the_limit_is_per_process_and_per_window_of_wall_time() -> None:
    limits = Limits(burst=2, interval_s=10.0, delay_s=0.1)
    before = [killed(wall_s=1.0), killed(wall_s=5.0), killed("pusher_r", wall_s=6.0)]
    # pusher_l: two restarts in the last 10 s already -> the third exit ends the run.
    decision = decide("on-failure", killed(wall_s=9.0), before, limits, agents=ROBOTS)
    assert isinstance(decision, GiveUp)
    assert "restart limit reached (2 restarts within 10 s)" in decision.reason
    assert decision.reason.startswith("pusher_l killed by SIGKILL")
    # Later, the first has left the window: restarted again.
    assert decide("on-failure", killed(wall_s=11.5), before, limits, agents=ROBOTS) == Restart(0.1)
    # Another process has its own count.
    assert decide(
        "on-failure", killed("pusher_r", wall_s=9.0), before, limits, agents=ROBOTS
    ) == Restart(0.1)


def test_how_a_process_ended_reads_as_a_person_would_say_it() -> None:
    assert how_it_ended(SIGKILL) == "killed by SIGKILL"
    assert how_it_ended(1) == "exited with code 1"
    assert how_it_ended(-200) == "killed by signal 200"
    assert (signal_name(SIGKILL), signal_name(0), signal_name(-200)) == (
        "SIGKILL", None, "signal 200"
    )  # fmt: skip
    assert describe(killed(sim_s=12.34)) == "pusher_l killed by SIGKILL at sim 12.3 s"


def test_the_supervisor_books_each_exit_its_restart_and_its_rejoining() -> None:
    book = Supervisor("on-failure", Limits(burst=1, interval_s=60.0, delay_s=0.1), agents=ROBOTS)
    assert isinstance(book.on_exit("pusher_l", SIGKILL, 10.0, 8.0), Restart)
    assert book.awaiting("pusher_l") and not book.awaiting("watcher")
    book.rejoined("pusher_l", 11.5)
    book.rejoined("pusher_l", 12.0)  # only the first word of the new life counts
    assert not book.awaiting("pusher_l")
    assert isinstance(book.on_exit("pusher_l", 1, 20.0, 9.0), GiveUp)  # limit: 1
    first, second = book.exits()
    assert (first.process, first.signal, first.exit_code, first.sim_time_s) == (
        "pusher_l", "SIGKILL", None, 8.0
    )  # fmt: skip
    assert first.restarted is True and first.rejoin_s == pytest.approx(1.5)
    assert (second.signal, second.exit_code, second.restarted, second.rejoin_s) == (
        None, 1, False, None
    )  # fmt: skip
    book.forget_last()  # the run was over after all
    assert [e.process for e in book.exits()] == ["pusher_l"]


def test_an_exit_booked_again_keeps_when_it_was_seen_and_takes_the_later_sim_time() -> None:
    # The launcher books the run's last exit again once the lockstep clock has settled.
    book = Supervisor("never", agents=ROBOTS)
    first = book.on_exit("pusher_l", -9, 20.0, 8.0)
    seen = book.forget_last()
    again = book.on_exit("pusher_l", -9, seen, 8.2)
    assert isinstance(first, GiveUp) and isinstance(again, GiveUp)
    assert "8.0" in first.reason and "8.2" in again.reason
    [exit_] = book.exits()
    assert exit_.sim_time_s == 8.2 and seen == 20.0


def test_a_restart_names_its_first_tick_and_the_other_agents_that_are_down() -> None:
    argv = ["agent", "pusher_l", "paper_static"]
    everyone = {"sim", "recorder", "watcher", "pusher_l", "pusher_r"}
    assert restart_argv(argv, "pusher_l", 270, everyone - {"pusher_l"}, ROBOTS) == [
        *argv, "--first-tick", "270",
    ]  # fmt: skip
    # Its partner down too (two pushers down at once): said, so it does not wait for it.
    assert restart_argv(argv, "pusher_l", 270, {"sim", "recorder", "watcher"}, ROBOTS) == [
        *argv, "--first-tick", "270", "--gone", "pusher_r",
    ]  # fmt: skip
    # Only agents are named, in a fixed order, never the one started.
    assert restart_argv(argv, "watcher", 5, {"sim"}, ROBOTS) == [
        *argv, "--first-tick", "5", "--gone", "pusher_l", "--gone", "pusher_r",
    ]  # fmt: skip


def test_a_restart_names_any_robot_of_the_team_that_is_down() -> None:
    # A team with a spare: the spare is an agent like the others, named by its id.
    team = ("w1", "left", "right", "spare_1")
    argv = ["agent", "left", "paper_static_spare"]
    assert restart_argv(argv, "left", 9, {"sim", "w1", "right"}, team) == [
        *argv, "--first-tick", "9", "--gone", "spare_1",
    ]  # fmt: skip
    children = {"sim": ["sim", "x"], "recorder": ["record", "f"], **{r: ["agent", r] for r in team}}
    assert agents_of(children) == team
    assert isinstance(decide("on-failure", killed("spare_1"), [], agents=team), Restart)
    assert isinstance(decide("on-failure", killed("recorder"), [], agents=team), GiveUp)
