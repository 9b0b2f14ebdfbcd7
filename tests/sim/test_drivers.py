"""The motor drivers' rule (sim/drivers.py): a robot runs on its newest wheel command until that
is older than the command timeout — in lockstep as in realtime — so that one lost command does
not stop a robot (issue 13: a stop at every lost command yawed the box onto an obstacle)."""

from __future__ import annotations

import asyncio

from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from bus_schemas.keys import ROBOTS, RunKeys
from pushwatch.bus.ticks import TickInputs
from pushwatch.nodes.sim_clock import Commands, Liveness, LockstepClock, RealtimeClock
from sim.drivers import COMMAND_TIMEOUT_S, command_drives, command_timeout_ticks

TEN_HZ_NS = 100_000_000


def _command(tick: int) -> m.WheelCommand:
    header = Sequencer("pusher_l").header(tick, tick * TEN_HZ_NS)
    return m.WheelCommand(header=header, robot="pusher_l", phi_l_radps=4.0, phi_r_radps=4.0)


def _lockstep() -> LockstepClock:
    wake = asyncio.Event()
    return LockstepClock(
        Commands(ROBOTS, arrived=wake), Liveness(ROBOTS, changed=wake), TickInputs(None),  # type: ignore[arg-type]
        RunKeys("r"), lambda _kind, _detail: None, wake, control_period_ns=TEN_HZ_NS,
    )  # fmt: skip


def test_the_timeout_is_half_a_second_of_ticks() -> None:
    assert COMMAND_TIMEOUT_S == 0.5
    assert command_timeout_ticks(TEN_HZ_NS) == 5
    assert command_timeout_ticks(50_000_000) == 10  # 20 Hz
    assert command_timeout_ticks(2_000_000_000) == 1  # never below one tick


def test_a_command_drives_until_it_is_older_than_the_timeout_never_before_its_tick() -> None:
    assert [command_drives(10, tick, 5) for tick in range(9, 17)] == [
        False, True, True, True, True, True, True, False,
    ]  # fmt: skip


def test_in_lockstep_a_lost_command_leaves_the_robot_on_the_one_before() -> None:
    clock = _lockstep()
    assert clock.drives(_command(10), 10)
    assert clock.drives(_command(10), 11)  # the command of 11 was lost: 10's still drives
    assert clock.drives(_command(10), 15)
    assert not clock.drives(_command(10), 16)  # 0.6 s without a command: stopped


def test_lockstep_and_realtime_apply_the_same_rule() -> None:
    lockstep, realtime = _lockstep(), RealtimeClock(TEN_HZ_NS, 1.0)
    for tick in range(10, 20):
        assert lockstep.drives(_command(10), tick) == realtime.drives(_command(10), tick)
