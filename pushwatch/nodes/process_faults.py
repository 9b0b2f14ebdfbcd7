"""The simulator's side of process faults (kill, restart, freeze, resume).

The simulator is the run's clock, so it says *when*: at the first tick whose time has come it
publishes the step on ``faults/sim`` (so the recording has it) and the launcher, which owns the
processes, carries it out and acknowledges on ``events/launcher``. In lockstep the simulator
waits for the acknowledgement, and for a killed agent's liveliness token to vanish (or a
restarted one's to appear), before it publishes the tick: every agent then sees the same world
at the same tick, run after run. In realtime nothing waits; the clock goes on as it would.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import LAUNCHER, SIMULATOR, RunKeys
from pushwatch.bus.zenoh_bus import Bus
from pushwatch.faults.plan import NOT_AGENTS
from pushwatch.faults.schedule import ProcessStep, ProcessTimeline

ACK_TIMEOUT_S = 30.0  # the launcher only sends a signal (or starts an interpreter: see below)
RESTART_TIMEOUT_S = 60.0  # a fresh interpreter with zenoh, numpy and the strategy imported
POLL_S = 0.01
DONE_KIND = "process_fault_done"  # the launcher's acknowledgement, detail = the step's detail

Emit = Callable[[str, str], None]  # (kind, detail) published on faults/sim


class ProcessFaultError(Exception):
    """A step was not carried out in time (no launcher, or a process that does not come)."""


@dataclass
class Acknowledgements:
    """The launcher's "done" per step, and each agent's word that it saw a peer go or come.

    ``noticed`` holds (agent, kind, peer, tick): an agent reports ``peer_lost`` /
    ``peer_back`` stamped with the tick it waits for, the very tick the simulator holds back.
    """

    team: tuple[str, ...]  # the robots' ids: whose word counts
    done: set[str] = field(default_factory=set)
    noticed: set[tuple[str, str, str, int]] = field(default_factory=set)

    def on_event(self, _key: str, payload: bytes) -> None:
        try:
            event = codec.decode(m.Event, payload)
        except codec.DecodeError:
            return
        if event.source == LAUNCHER and event.kind == DONE_KIND:
            self.done.add(event.detail)
        elif event.kind in ("peer_lost", "peer_back") and event.source in self.team:
            peer = event.detail.split(" ", 1)[0]
            self.noticed.add((event.source, event.kind, peer, event.header.tick))


class ProcessFaults:
    """Fires the plan's process steps at their ticks and, in lockstep, waits until they are done.

    ``alive`` is the simulator's own view of the liveliness tokens, kept by ``on_alive(key,
    up)``; a query of the bus stands in for a token notification that is slow to come. The
    plan is how the simulator knows that an agent has *ended* (``ended``: killed, until it is
    restarted): a token that vanishes otherwise is only out of sight. ``returned`` is the
    clock's set of agents back from a loss to be asked their tick again: a restarted agent is
    not one (it starts at the tick it was started for).
    """

    def __init__(
        self,
        bus: Bus,
        keys: RunKeys,
        timeline: ProcessTimeline,
        *,
        lockstep: bool,
        alive: set[str],
        on_alive: Callable[[str, bool], None],
        emit: Emit,
        ended: set[str] | None = None,
        returned: set[str] | None = None,
        team: tuple[str, ...],
    ) -> None:
        self.bus = bus
        self.keys = keys
        self.timeline = timeline
        self.lockstep = lockstep
        self.alive = alive
        self.on_alive = on_alive
        self.emit = emit
        self.ended = set() if ended is None else ended
        self.returned = set() if returned is None else returned
        self.acks = Acknowledgements(team)
        self.fired: list[ProcessStep] = []
        self.frozen: set[str] = set()
        self.deaf: set[str] = set()  # cut off from the simulator by a partition, now

    def wire(self) -> None:
        self.bus.subscribe(self.keys.all_events, self.acks.on_event)

    async def at(self, sim_time_s: float, tick: int) -> None:
        # An agent the plan cuts off from the simulator now saw the step all the same (tokens
        # are no messages), but its word on it is lost in the cut: waiting for it would hold
        # the clock, and so the cut's end, for ever.
        self.deaf = self.timeline.cut_off(SIMULATOR, (*NOT_AGENTS, *self.acks.team), sim_time_s)
        for step in self.timeline.due(sim_time_s):
            if step.op == "kill":
                self.ended.add(step.process)  # before it is carried out: its loss is planned
            elif step.op == "restart":
                self.ended.discard(step.process)
            self.emit(step.event_kind, step.detail)
            self.fired.append(step)
            if step.op == "freeze":
                self.frozen.add(step.process)
            elif step.op == "resume":
                self.frozen.discard(step.process)
            if self.lockstep:
                await self._carried_out(step)
                await self._noticed(step, tick)

    async def _noticed(self, step: ProcessStep, tick: int) -> None:
        """Until every other agent that can hear has seen the token go (kill) or come back
        (restart). The simulator's own view is not enough: as the agents' router it can learn
        of a token before it has passed the news on, and an agent that saw tick ``tick`` first
        would act on a partner it still believes gone (or alive)."""
        kind = {"kill": "peer_lost", "restart": "peer_back"}.get(step.op)
        if kind is None:
            return

        def everyone_knows() -> bool:
            listeners = [
                r
                for r in self.acks.team
                if r != step.process
                and r in self.alive
                and r not in self.frozen
                and r not in self.deaf
            ]
            return all((r, kind, step.process, tick) in self.acks.noticed for r in listeners)

        await _until(
            everyone_knows,
            ACK_TIMEOUT_S,
            f"the team did not notice `{step.detail}` within {ACK_TIMEOUT_S:g} s",
        )

    async def _carried_out(self, step: ProcessStep) -> None:
        await _until(
            lambda: step.detail in self.acks.done,
            ACK_TIMEOUT_S,
            f"no launcher carried out `{step.detail}` (process faults need `pushwatch run`)",
        )
        if step.op == "kill":
            await _until(
                lambda: step.process not in self.alive,
                ACK_TIMEOUT_S,
                f"{step.process} was killed but its liveliness token stayed",
            )
        elif step.op == "restart":
            await self._came_back(step.process)
            self.returned.discard(step.process)

    async def _came_back(self, process: str) -> None:
        key = self.keys.alive(process)
        deadline = time.monotonic() + RESTART_TIMEOUT_S
        next_query = time.monotonic() + 1.0
        while process not in self.alive:
            if time.monotonic() > deadline:
                raise ProcessFaultError(f"{process} did not come back within {RESTART_TIMEOUT_S} s")
            if time.monotonic() > next_query:
                if key in await self.bus.query_alive(key):
                    self.on_alive(key, True)
                next_query = time.monotonic() + 1.0
            await asyncio.sleep(POLL_S)


async def _until(condition: Callable[[], bool], timeout_s: float, failure: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise ProcessFaultError(failure)
        await asyncio.sleep(POLL_S)
