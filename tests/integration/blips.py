"""A run started by hand against `pushwatch router`, one process's link cut mid-run (issue 11).

Every process is started on its own as on its host (tests/deploy/procs.py), all of them clients
of one `pushwatch router`; one of them reaches the router through a :class:`CuttableProxy`,
which cuts its link for a while at a tick of the run. An observer session on the router (not
through the proxy) watches the clock, the events, the liveliness tokens and the verdict.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass, field
from pathlib import Path

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import PUSHERS, SIMULATOR, WATCHER, RunKeys
from pushwatch.bus.zenoh_bus import BusConfig, open_bus
from tests.conftest import free_port
from tests.deploy.procs import Proc, Processes
from tests.harness.link_cut import CutRecord, proxied

CUT_AT_TICK = 150  # 15 s of simulation: the formation is on its way, the obstacle ahead
START_TIMEOUT_S = 60.0
RUN_TIMEOUT_S = 150.0
EXIT_TIMEOUT_S = 15.0


@dataclass
class CutRun:
    """What a run with a cut link came to, as seen from outside."""

    summary: m.RunSummary | None
    codes: dict[str, int | None]  # exit codes after the verdict (None: still running)
    cut: CutRecord
    events: list[m.Event] = field(default_factory=list)
    # the cut process was running when its token was back in the observer's sight
    running_when_back: bool | None = None
    back_after_s: float | None = None  # link open again -> its token back in sight
    proxy_accepts: list[float] = field(default_factory=list)  # connections relayed (monotonic)
    logs: str = ""

    def kinds(self, source: str) -> list[str]:
        return [e.kind for e in self.events if e.source == source]

    @property
    def reconnect_s(self) -> float | None:
        """From the link open again to the cut process's new TCP connection through it."""
        ended = self.cut.ended
        later = [t for t in self.proxy_accepts if ended is not None and t >= ended]
        return None if not later else later[0] - ended  # type: ignore[operator]


def run_with_cut(
    tmp_path: Path,
    run_id: str,
    process: str,
    cut_s: float,
    *,
    at_tick: int = CUT_AT_TICK,
    scenario: str = "paper_static",
    sim_args: tuple[str, ...] = (),
) -> CutRun:
    """The team started by hand; ``process``'s link cut for ``cut_s`` at ``at_tick`` (0: never
    cut, the baseline)."""
    procs = Processes(tmp_path / "logs")
    try:
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        router = procs.pushwatch("router", "router", "--listen", endpoint)
        procs.wait_for_output(router, "listening")
        with proxied(endpoint, lifetime_s=RUN_TIMEOUT_S + 60) as proxy:
            result = asyncio.run(
                _observe(procs, endpoint, proxy, run_id, process, cut_s, at_tick, scenario,
                         sim_args)
            )  # fmt: skip
            result.proxy_accepts = list(proxy.accept_times)
        result.logs = procs.report()
        return result
    finally:
        procs.stop_all()


async def _observe(
    procs: Processes,
    endpoint: str,
    proxy: object,
    run_id: str,
    process: str,
    cut_s: float,
    at_tick: int,
    scenario: str,
    sim_args: tuple[str, ...],
) -> CutRun:
    from tests.harness.link_cut import CuttableProxy

    assert isinstance(proxy, CuttableProxy)
    keys = RunKeys(run_id)
    loop = asyncio.get_running_loop()
    newest = [-1]
    summaries: list[m.RunSummary] = []
    events: list[m.Event] = []
    backs: list[float] = []  # when the cut process's token came back in sight
    team: dict[str, Proc] = {}
    running_when_back: list[bool] = []

    def on_clock(_key: str, payload: bytes) -> None:
        newest[0] = max(newest[0], codec.decode(m.ClockTick, payload).header.tick)

    def on_alive(key: str, alive: bool) -> None:
        if alive and key.rsplit("/", 1)[-1] == process and team:
            backs.append(time.monotonic())
            running_when_back.append(team[process].popen.poll() is None)

    with open_bus(BusConfig(connect=(endpoint,)), loop) as bus:
        bus.subscribe(keys.clock, on_clock)
        bus.subscribe(keys.summary, lambda _k, p: summaries.append(codec.decode(m.RunSummary, p)))
        bus.subscribe(keys.all_events, lambda _k, p: events.append(codec.decode(m.Event, p)))
        bus.watch_alive(keys.all_alive, on_alive)

        def common(name: str) -> list[str]:
            via = proxy.endpoint if name == process else endpoint
            return ["--run-id", run_id, "--connect", via]

        team[SIMULATOR] = procs.pushwatch(SIMULATOR, "sim", scenario, *common(SIMULATOR), *sim_args)
        for robot in (WATCHER, *PUSHERS):
            team[robot] = procs.pushwatch(robot, "agent", robot, scenario, *common(robot))
        await _until(lambda: newest[0] >= at_tick, START_TIMEOUT_S, procs, "the cut's tick")
        backs.clear()
        running_when_back.clear()
        if cut_s > 0:
            cut = proxy.cut(cut_s)
        else:  # no cut: the same run as a baseline
            cut = CutRecord(started=time.monotonic(), ended=time.monotonic())
        await _until(lambda: bool(summaries), RUN_TIMEOUT_S, procs, "the verdict")
        deadline = time.monotonic() + EXIT_TIMEOUT_S
        while any(p.popen.poll() is None for p in team.values()) and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.1)  # the last events handed over by Zenoh's thread
    back = [t for t in backs if cut.ended is not None and t >= cut.ended]
    return CutRun(
        summary=summaries[0],
        codes={name: p.popen.poll() for name, p in team.items()},
        cut=cut,
        events=events,
        running_when_back=running_when_back[-1] if running_when_back else None,
        back_after_s=None if not back or cut.ended is None else back[0] - cut.ended,
    )


async def _until(condition: object, timeout_s: float, procs: Processes, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise AssertionError(f"no {what} within {timeout_s:g} s\n{procs.report()}")
        await asyncio.sleep(0.01)
