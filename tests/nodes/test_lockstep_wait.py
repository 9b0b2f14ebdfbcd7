"""The simulator's lockstep wait: the command of the tick from every agent that has not ended
(one out of sight too: its link may be down), or the last-resort deadline, after which the run
says it is no longer deterministic."""

from __future__ import annotations

import asyncio

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from bus_schemas.keys import ROBOTS, RunKeys
from bus_schemas.scenario import load
from pushwatch.bus.zenoh_bus import BusConfig, open_bus
from pushwatch.nodes.sim_clock import REASK_S, LockstepClock
from pushwatch.nodes.simulator import Options, Simulator

DEADLINE_S = 0.3


def _simulator(
    bus: object, run_id: str, deadline_s: float = DEADLINE_S, **fields: float
) -> Simulator:
    opts = Options(
        scenario=load("paper_static"),
        keys=RunKeys(run_id),
        seed=0,
        clock="lockstep",
        rate=1.0,
        wait_for=(),
        lockstep_deadline_s=deadline_s,
        **fields,  # type: ignore[arg-type]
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


def test_an_agent_the_plan_ended_is_not_waited_for(router: str, run_id: str) -> None:
    async def body() -> Simulator:
        with open_bus(BusConfig(connect=(router,)), asyncio.get_running_loop()) as bus:
            sim = _simulator(bus, run_id)
            waiting = asyncio.create_task(clock(sim).wait(0))
            _answer(sim, 0, list(ROBOTS[:2]))
            await asyncio.sleep(0.01)
            assert not waiting.done()
            sim.liveness.ended.add(ROBOTS[2])  # the fault plan kills it: its loss is planned
            sim.liveness.on_change(sim.keys.alive(ROBOTS[2]), False)
            await asyncio.wait_for(waiting, DEADLINE_S / 2)
            return sim

    sim = asyncio.run(body())
    assert sim.deterministic
    assert sim.liveness.lost == [ROBOTS[2]]


def test_an_agent_out_of_sight_is_waited_for_and_asked_again_when_back(
    router: str, run_id: str
) -> None:
    """A token that vanishes is not an agent that ended: its link may be down. The tick waits
    for it (within the deadline), is asked again when it is back, and goes on at its answer."""
    cut = ROBOTS[0]

    async def body() -> Simulator:
        loop = asyncio.get_running_loop()
        asked: list[float] = []
        with open_bus(BusConfig(connect=(router,)), loop) as bus:
            sim = _simulator(bus, run_id, deadline_s=10 * DEADLINE_S)
            clock(sim).reask = lambda: asked.append(loop.time())
            waiting = asyncio.create_task(clock(sim).wait(0))
            _answer(sim, 0, list(ROBOTS[1:]))
            sim.liveness.on_change(sim.keys.alive(cut), False)
            await asyncio.sleep(DEADLINE_S / 2)
            assert not waiting.done() and not asked  # out of sight: waited for, not asked
            sim.liveness.on_change(sim.keys.alive(cut), True)
            await asyncio.sleep(0.01)
            assert len(asked) == 1  # at once when it is back
            await asyncio.sleep(REASK_S * 1.5)
            assert len(asked) == 2  # and again while it does not answer
            _answer(sim, 0, [cut])
            await asyncio.wait_for(waiting, DEADLINE_S)
            return sim

    sim = asyncio.run(body())
    assert not clock(sim).tripped and not clock(sim).unresponsive
    assert not sim.liveness.returned  # it answered: nothing left to ask
    assert not sim.deterministic  # the path depended on when the cut came and went


def test_the_deadline_does_not_run_while_no_agent_is_in_sight(router: str, run_id: str) -> None:
    """Every token gone at once is the simulator's own link (or everyone's) down: nobody to
    blame for a hung tick. It waits for them to come back, or ends after the unseen limit."""

    async def body() -> tuple[Simulator, Simulator]:
        loop = asyncio.get_running_loop()
        with open_bus(BusConfig(connect=(router,)), loop) as bus:
            sim = _simulator(bus, run_id)
            waiting = asyncio.create_task(clock(sim).wait(0))
            for robot in ROBOTS:
                sim.liveness.on_change(sim.keys.alive(robot), False)
            await asyncio.sleep(DEADLINE_S * 2)
            assert not waiting.done()
            assert sim.over() is None
            for robot in ROBOTS:
                sim.liveness.on_change(sim.keys.alive(robot), True)
            _answer(sim, 0, list(ROBOTS))
            await asyncio.wait_for(waiting, DEADLINE_S)
            # Out of sight for longer than the limit: the wait ends, and so does the run.
            gone = _simulator(bus, run_id, unseen_limit_s=DEADLINE_S)
            gone.commands.current_tick = 0
            for robot in ROBOTS:
                gone.liveness.on_change(gone.keys.alive(robot), False)
            await asyncio.wait_for(clock(gone).wait(0), DEADLINE_S * 3)
            return sim, gone

    sim, gone = asyncio.run(body())
    assert not clock(sim).tripped and not clock(sim).unresponsive
    assert not clock(gone).tripped
    assert gone.over() == f"no agent in sight for {DEADLINE_S:g} s"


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


def test_an_agent_cut_off_longer_than_the_deadline_is_waited_for_again_when_back(
    router: str, run_id: str
) -> None:
    """Out of sight past the deadline, it is not waited for (its robot stands); back in sight,
    it is waited for and asked again: a long cut costs one deadline, not the rest of the run."""
    cut = ROBOTS[2]
    others = list(ROBOTS[:2])

    async def body() -> tuple[Simulator, int]:
        loop = asyncio.get_running_loop()
        asked: list[float] = []
        with open_bus(BusConfig(connect=(router,)), loop) as bus:
            sim = _simulator(bus, run_id)
            clock(sim).reask = lambda: asked.append(loop.time())
            sim.liveness.on_change(sim.keys.alive(cut), False)
            _answer(sim, 0, others)
            await asyncio.wait_for(clock(sim).wait(0), 10 * DEADLINE_S)  # the deadline trips
            assert clock(sim).unresponsive == {cut}
            sim.commands.current_tick = 1
            sim.liveness.on_change(sim.keys.alive(cut), True)
            _answer(sim, 1, others)
            waiting = asyncio.create_task(clock(sim).wait(1))
            await asyncio.sleep(DEADLINE_S / 2)
            assert not waiting.done()  # waited for again
            _answer(sim, 1, [cut])
            await asyncio.wait_for(waiting, DEADLINE_S)
            return sim, len(asked)

    sim, asked = asyncio.run(body())
    assert asked >= 1 and not clock(sim).unresponsive and not sim.liveness.returned
