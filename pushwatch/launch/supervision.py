"""The launcher's book of unplanned exits: each one, what the policy said, when it rejoined.

The launcher sees a process end that no fault plan ended; it asks :meth:`Supervisor.on_exit`,
which asks the policy (``restart_policy.decide``) with the exits seen before, and does what
comes back: start it again after the delay, the same way a planned restart does
(``Members.restart`` with ``--first-tick``), or end the run with the reason. When the new
process first speaks on the bus, :meth:`Supervisor.rejoined` notes how long it took. At the end
:meth:`Supervisor.exits` is what the report lists. No I/O here: the launcher brings the times.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pushwatch.launch.report import UnplannedExit
from pushwatch.launch.restart_policy import (
    LIMITS,
    Decision,
    Exit,
    Limits,
    Restart,
    RestartPolicy,
    decide,
    signal_name,
)


@dataclass
class _Entry:
    exit: Exit
    restarted: bool
    rejoined_wall_s: float | None = None


@dataclass
class Supervisor:
    policy: RestartPolicy
    limits: Limits = LIMITS
    entries: list[_Entry] = field(default_factory=list)
    agents: tuple[str, ...] = ()  # the run's robots: only an agent is restarted

    def on_exit(self, process: str, returncode: int, wall_s: float, sim_time_s: float) -> Decision:
        """An unplanned exit seen at ``wall_s`` (monotonic): restart, or give up (and why)."""
        exit_ = Exit(process, returncode, wall_s, sim_time_s)
        earlier = [e.exit for e in self.entries]
        decision = decide(self.policy, exit_, earlier, self.limits, agents=self.agents)
        self.entries.append(_Entry(exit_, restarted=isinstance(decision, Restart)))
        return decision

    def forget_last(self) -> float:
        """The last exit was the run's end after all (its verdict was on its way): no news.
        Returns when it was seen (monotonic), for booking it again."""
        return self.entries.pop().exit.wall_s

    def awaiting(self, process: str) -> bool:
        """Whether ``process`` was restarted and has not spoken since."""
        last = self._last_of(process)
        return last is not None and last.restarted and last.rejoined_wall_s is None

    def rejoined(self, process: str, wall_s: float) -> None:
        """The restarted ``process`` spoke on the bus (its first message of the new life)."""
        last = self._last_of(process)
        if last is not None and last.restarted and last.rejoined_wall_s is None:
            last.rejoined_wall_s = wall_s

    def exits(self) -> list[UnplannedExit]:
        return [_reported(e) for e in self.entries]

    def _last_of(self, process: str) -> _Entry | None:
        return next((e for e in reversed(self.entries) if e.exit.process == process), None)


def _reported(entry: _Entry) -> UnplannedExit:
    code = entry.exit.returncode
    rejoin = None
    if entry.rejoined_wall_s is not None:
        rejoin = entry.rejoined_wall_s - entry.exit.wall_s
    return UnplannedExit(
        process=entry.exit.process,
        signal=signal_name(code),
        exit_code=None if code < 0 else code,
        sim_time_s=entry.exit.sim_time_s,
        restarted=entry.restarted,
        rejoin_s=rejoin,
    )
