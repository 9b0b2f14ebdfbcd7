"""An agent that cannot see the simulator goes on waiting: it is out of sight, not ended (its
link or the simulator's may be down). It ends when the simulator says so (the verdict, or its
end notice), or after ``--unseen-limit-s`` without it: one line on stderr, exit code 1."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import time

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import ROBOTS, SIMULATOR, WATCHER, RunKeys
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.zenoh_bus import BusConfig, open_bus

LIMIT_S = 1.5


def test_an_agent_waits_out_a_lost_simulator_then_gives_up_in_one_line(
    router: str, run_id: str
) -> None:
    keys = RunKeys(run_id)
    agent = subprocess.Popen(
        [sys.executable, "-m", "pushwatch", "agent", WATCHER, "paper_static", "--run-id", run_id,
         "--connect", router, "--unseen-limit-s", str(LIMIT_S)],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip

    async def stand_in_simulator() -> float:
        """A simulator's token that comes, goes, comes back within the limit and goes."""
        loop = asyncio.get_running_loop()
        cfg = BusConfig(connect=(router,))
        with open_bus(cfg, loop) as watch:
            seen: list[bool] = []
            watch.watch_alive(keys.alive(WATCHER), lambda _k, alive: seen.append(alive))
            for _ in range(3):  # out of sight shortly, twice: not over, the limit starts again
                with open_bus(cfg, loop) as sim:
                    sim.declare_alive(keys.alive(SIMULATOR))
                    deadline = time.monotonic() + 30
                    while not seen and time.monotonic() < deadline:
                        await asyncio.sleep(0.05)  # the agent is up and sees us
                    await asyncio.sleep(0.2)
                await asyncio.sleep(LIMIT_S * 0.6)
                assert agent.poll() is None, agent.communicate()
        return time.monotonic()

    try:
        gone_at = asyncio.run(stand_in_simulator()) - LIMIT_S * 0.6
        _, err = agent.communicate(timeout=30)
        gave_up_after = time.monotonic() - gone_at
    finally:
        if agent.poll() is None:
            agent.kill()
            agent.communicate()
    assert agent.returncode == 1
    assert err.strip().splitlines() == [
        f"pushwatch: {WATCHER}: the simulator has been out of sight for {LIMIT_S:g} s"
    ]
    assert gave_up_after >= LIMIT_S


def test_an_agent_ends_on_the_simulators_end_notice(router: str, run_id: str) -> None:
    """Where an ACL keeps truth/** (the verdict too) from the agents, the end notice on the
    agent's own sim/<robot>/end is what ends it: exit 0, nothing on stderr."""
    keys = RunKeys(run_id)
    agent = subprocess.Popen(
        [sys.executable, "-m", "pushwatch", "agent", "pusher_l", "paper_static", "--run-id",
         run_id, "--connect", router],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip

    async def stand_in_simulator() -> None:
        loop = asyncio.get_running_loop()
        with open_bus(BusConfig(connect=(router,)), loop) as sim:
            seen: list[bool] = []
            sim.watch_alive(keys.alive("pusher_l"), lambda _k, alive: seen.append(alive))
            sim.declare_alive(keys.alive(SIMULATOR))
            deadline = time.monotonic() + 30
            while not seen and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            out = Outbox(sim, SIMULATOR)
            out.event(keys.end("pusher_l"), 0, 0, "not_the_end", "ignored")
            await asyncio.sleep(0.5)
            assert agent.poll() is None
            out.event(keys.end("pusher_l"), 0, 0, "run_over", "the run is over")
            await asyncio.to_thread(agent.wait, 20)

    try:
        asyncio.run(stand_in_simulator())
        _, err = agent.communicate(timeout=5)
    finally:
        if agent.poll() is None:
            agent.kill()
            agent.communicate()
    assert agent.returncode == 0 and err == ""


def test_a_simulator_with_no_agent_in_sight_waits_then_ends_the_run_in_one_line(
    router: str, run_id: str
) -> None:
    """No agent in sight at all (its own link down, or everyone's) stops no clock and trips no
    deadline; only after --unseen-limit-s does it end the run: a verdict saying so, exit 1."""
    keys = RunKeys(run_id)
    sim = subprocess.Popen(
        [sys.executable, "-m", "pushwatch", "sim", "paper_static", "--run-id", run_id,
         "--connect", router, "--unseen-limit-s", str(LIMIT_S)],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip

    async def stand_in_agents() -> tuple[list[m.RunSummary], float]:
        loop = asyncio.get_running_loop()
        cfg = BusConfig(connect=(router,))
        summaries: list[m.RunSummary] = []
        with open_bus(cfg, loop) as watch:
            ticks: list[int] = []
            watch.subscribe(keys.clock, lambda _k, _p: ticks.append(0))
            watch.subscribe(
                keys.summary, lambda _k, p: summaries.append(codec.decode(m.RunSummary, p))
            )
            with open_bus(cfg, loop) as team:
                for robot in ROBOTS:
                    team.declare_alive(keys.alive(robot))
                deadline = time.monotonic() + 30
                while not ticks and time.monotonic() < deadline:
                    await asyncio.sleep(0.05)  # tick 0 is out: the simulator waits for us
                assert ticks
            gone_at = time.monotonic()
            await asyncio.sleep(LIMIT_S * 0.6)
            assert sim.poll() is None and not summaries  # waiting, not over
            await asyncio.to_thread(sim.wait, 20)
            await asyncio.sleep(0.1)
        return summaries, time.monotonic() - gone_at

    try:
        summaries, ended_after = asyncio.run(stand_in_agents())
        _, err = sim.communicate(timeout=5)
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.communicate()
    assert sim.returncode == 1
    assert err.strip().splitlines() == [f"pushwatch: sim: no agent in sight for {LIMIT_S:g} s"]
    assert [s.reason for s in summaries] == [f"no agent in sight for {LIMIT_S:g} s"]
    assert summaries[0].ticks == 0 and not summaries[0].success
    assert ended_after >= LIMIT_S
