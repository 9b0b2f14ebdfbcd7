"""The simulator's lockstep wait: every live agent's command of the tick, or the last-resort
deadline, after which the run says it is no longer deterministic."""

from __future__ import annotations

import asyncio

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from bus_schemas.keys import ROBOTS, RunKeys
from bus_schemas.scenario import load
from pushwatch.bus.zenoh_bus import BusConfig, open_bus
from pushwatch.nodes.sim_clock import LockstepClock
from pushwatch.nodes.simulator import Options, Simulator

DEADLINE_S = 0.3


def _simulator(bus: object, run_id: str) -> Simulator:
    opts = Options(
        scenario=load("paper_static"),
        keys=RunKeys(run_id),
        seed=0,
        clock="lockstep",
        rate=1.0,
        wait_for=(),
        lockstep_deadline_s=DEADLINE_S,
    )
    sim = Simulator(bus, opts)  # type: ignore[arg-type]
    sim.liveness.alive.update(ROBOTS)  # as if every agent's token were there
    return sim


def clock(sim: Simulator) -> LockstepClock:
    assert isinstance(sim.clock, LockstepClock)
    return sim.clock


def _answer(sim: Simulator, tick: int, robots: list[str]) -> None:
    """The commands of ``robots`` for ``tick`` arrive, as from the bus."""
    for robot in robots:
        header = Sequencer(robot).header(tick, 0)
        cmd = m.WheelCommand(header=header, robot=robot, phi_l_radps=1, phi_r_radps=1)
        sim.commands.on_message(sim.keys.command(robot), codec.encode(cmd))


def test_the_wait_ends_when_every_live_agent_has_answered_the_tick(
    router: str, run_id: str
) -> None:
    async def body() -> Simulator:
        with open_bus(BusConfig(connect=(router,)), asyncio.get_running_loop()) as bus:
            sim = _simulator(bus, run_id)
            waiting = asyncio.create_task(clock(sim).wait(0))
            for robot in ROBOTS:
                await asyncio.sleep(0.01)
                assert not waiting.done()  # still owed by the robots not yet heard
                _answer(sim, 0, [robot])
            await asyncio.wait_for(waiting, DEADLINE_S / 2)  # well before the deadline
            return sim

    sim = asyncio.run(body())
    assert sim.deterministic
    assert not clock(sim).unresponsive


def test_an_agent_gone_is_not_waited_for(router: str, run_id: str) -> None:
    async def body() -> Simulator:
        with open_bus(BusConfig(connect=(router,)), asyncio.get_running_loop()) as bus:
            sim = _simulator(bus, run_id)
            waiting = asyncio.create_task(clock(sim).wait(0))
            _answer(sim, 0, list(ROBOTS[:2]))
            await asyncio.sleep(0.01)
            assert not waiting.done()
            sim.liveness.on_change(sim.keys.alive(ROBOTS[2]), False)
            await asyncio.wait_for(waiting, DEADLINE_S / 2)
            return sim

    sim = asyncio.run(body())
    assert sim.deterministic
    assert sim.liveness.lost == [ROBOTS[2]]


def test_a_hung_agent_trips_the_deadline_once_and_the_run_is_no_longer_deterministic(
    router: str, run_id: str
) -> None:
    hung = ROBOTS[1]
    others = [robot for robot in ROBOTS if robot != hung]

    async def body() -> tuple[Simulator, list[m.Event], float, float]:
        loop = asyncio.get_running_loop()
        events: list[m.Event] = []
        with open_bus(BusConfig(connect=(router,)), loop) as bus:
            bus.subscribe(
                RunKeys(run_id).all_events, lambda _k, p: events.append(codec.decode(m.Event, p))
            )
            sim = _simulator(bus, run_id)
            _answer(sim, 0, others)
            started = loop.time()
            await asyncio.wait_for(clock(sim).wait(0), 10 * DEADLINE_S)
            first_wait = loop.time() - started
            # The next tick: the hung agent is not waited for again (its robot stands still).
            sim.commands.current_tick = 1
            _answer(sim, 1, others)
            started = loop.time()
            await asyncio.wait_for(clock(sim).wait(1), 10 * DEADLINE_S)
            second_wait = loop.time() - started
            for _ in range(100):
                if events:
                    break
                await asyncio.sleep(0.01)
            return sim, events, first_wait, second_wait

    sim, events, first_wait, second_wait = asyncio.run(body())
    assert first_wait >= DEADLINE_S
    assert second_wait < DEADLINE_S
    assert not sim.deterministic
    assert clock(sim).unresponsive == {hung}
    assert [(e.kind, e.detail) for e in events] == [
        ("lockstep_deadline", f"tick 0: no command from {hung}")
    ]
