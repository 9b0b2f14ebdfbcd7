"""The launcher's side of process faults: it owns the child processes, so it carries them out.

The simulator announces each step of the plan on ``faults/sim`` at the tick it is due (see
``pushwatch/nodes/process_faults.py``); the launcher checks it against its own copy of the plan
(a step it does not know is ignored: the bus is not a remote control), sends the signal or
starts the process again, and acknowledges on ``events/launcher``.
"""

from __future__ import annotations

from typing import Protocol

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import LAUNCHER, RunKeys
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.zenoh_bus import Bus
from pushwatch.faults.plan import FaultPlan
from pushwatch.faults.schedule import ProcessStep, process_faults, process_steps
from pushwatch.nodes.process_faults import DONE_KIND


class Processes(Protocol):
    """What the launcher's team of children offers (``launcher.Team``)."""

    def kill(self, name: str) -> None: ...
    def restart(self, name: str, first_tick: int) -> None: ...
    def freeze(self, name: str) -> None: ...
    def resume(self, name: str) -> None: ...


class ProcessFaultExecutor:
    def __init__(self, plan: FaultPlan, team: Processes, keys: RunKeys) -> None:
        self.steps = {s.detail: s for s in process_steps(process_faults(plan))}
        self.team = team
        self.keys = keys
        self.done: list[ProcessStep] = []
        self._out: Outbox | None = None

    def wire(self, bus: Bus) -> None:
        self._out = Outbox(bus, LAUNCHER)
        bus.subscribe(self.keys.faults("sim"), self.on_request)

    def on_request(self, _key: str, payload: bytes) -> None:
        try:
            event = codec.decode(m.Event, payload)
        except codec.DecodeError:
            return
        step = self.steps.get(event.detail)
        if step is None or event.kind != step.event_kind:
            return
        if step not in self.done:
            # On the loop, synchronously: a signal, a reap of a SIGKILLed child or a Popen take
            # milliseconds, and the run waits for this anyway.
            self.carry_out(step, event.header.tick)
            self.done.append(step)
        self._acknowledge(step, event.header)

    def carry_out(self, step: ProcessStep, tick: int) -> None:
        if step.op == "kill":
            self.team.kill(step.process)
        elif step.op == "restart":
            self.team.restart(step.process, first_tick=tick)
        elif step.op == "freeze":
            self.team.freeze(step.process)
        else:
            self.team.resume(step.process)

    def _acknowledge(self, step: ProcessStep, request: m.Header) -> None:
        assert self._out is not None, "wire() first"
        key = self.keys.events(LAUNCHER)
        self._out.event(key, request.tick, request.stamp_ns, DONE_KIND, step.detail)
