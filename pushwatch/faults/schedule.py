"""Process faults (kill, restart, freeze) as a schedule in simulation time, for the launcher."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from pushwatch.faults.engine import partition_peers
from pushwatch.faults.plan import FaultPlan

ProcessAction = Literal["kill", "freeze"]
# What the launcher does: SIGKILL, start the same command again, SIGSTOP, SIGCONT.
Op = Literal["kill", "restart", "freeze", "resume"]


@dataclass(frozen=True, slots=True)
class ProcessFault:
    at_s: float
    process: str
    action: ProcessAction
    until_s: float | None  # kill: restart then (None: for good); freeze: resume then
    rule: str

    @property
    def detail(self) -> str:
        if self.action == "kill":
            then = "for good" if self.until_s is None else f"restart at {self.until_s:g} s"
            return f"{self.rule}: kill {self.process} at {self.at_s:g} s, {then}"
        return f"{self.rule}: freeze {self.process} from {self.at_s:g} s to {self.until_s:g} s"


@dataclass(frozen=True, slots=True)
class ProcessStep:
    """One thing for the launcher to do to one child at one sim time."""

    at_s: float
    process: str
    op: Op
    rule: str

    @property
    def event_kind(self) -> str:
        return f"fault_{self.op}"

    @property
    def detail(self) -> str:
        return f"{self.rule}: {self.op} {self.process} at {self.at_s:g} s"


def process_faults(plan: FaultPlan) -> list[ProcessFault]:
    """The plan's kill and freeze rules, by time (then process, rule: a stable order)."""
    out: list[ProcessFault] = []
    for rule in plan.process_rules:
        if rule.kill is not None:
            k = rule.kill
            until = None if k.restart_after_s is None else k.at_s + k.restart_after_s
            out.append(ProcessFault(k.at_s, k.process, "kill", until, rule.name))
        elif rule.freeze is not None:
            f = rule.freeze
            out.append(ProcessFault(f.at_s, f.process, "freeze", f.at_s + f.for_s, rule.name))
    return sorted(out, key=lambda p: (p.at_s, p.process, p.rule))


def process_steps(faults: list[ProcessFault]) -> list[ProcessStep]:
    """Each fault as its start and (if any) its end step, by time."""
    steps: list[ProcessStep] = []
    for f in faults:
        steps.append(ProcessStep(f.at_s, f.process, f.action, f.rule))
        if f.until_s is not None:
            end: Op = "restart" if f.action == "kill" else "resume"
            steps.append(ProcessStep(f.until_s, f.process, end, f.rule))
    # The end of one fault before the start of the next at the same instant (validated apart).
    rank = {"restart": 0, "resume": 0, "kill": 1, "freeze": 1}
    return sorted(steps, key=lambda s: (s.at_s, rank[s.op], s.process, s.rule))


class ProcessTimeline:
    """A cursor over the steps: ``due(t)`` returns, once, every step whose time has come."""

    def __init__(self, plan: FaultPlan) -> None:
        self._steps = process_steps(process_faults(plan))
        self._next = 0
        self._partitions = tuple(rule for rule in plan.rules if rule.partition is not None)

    def cut_off(self, receiver: str, processes: Sequence[str], sim_time_s: float) -> set[str]:
        """The processes whose messages stamped ``sim_time_s`` the plan's partitions keep from
        ``receiver`` (``processes``: the run's): what it can wait for from them never comes."""
        cut: set[str] = set()
        for rule in self._partitions:
            start, end = rule.window
            if start <= sim_time_s < end:
                cut |= partition_peers(rule, receiver, processes)
        return cut

    def due(self, sim_time_s: float) -> list[ProcessStep]:
        start = self._next
        while self._next < len(self._steps) and self._steps[self._next].at_s <= sim_time_s:
            self._next += 1
        return self._steps[start : self._next]

    @property
    def remaining(self) -> list[ProcessStep]:
        return self._steps[self._next :]

    @property
    def next_at_s(self) -> float | None:
        return self._steps[self._next].at_s if self._next < len(self._steps) else None
