"""What the launcher does when a process of the run ends that nothing planned to end: the policy.

Like systemd's ``Restart=``: ``on-failure`` starts an agent that failed (killed by a signal, or
exited with a code other than 0) again, and it rejoins the run as a planned restart does;
``never`` ends the run there, honestly. A restart limit, as systemd's ``StartLimitBurst`` in
``StartLimitIntervalSec``, keeps a crash loop from going on for ever: at most ``burst``
restarts of one process within ``interval_s`` of wall time, then the run ends naming it.

What can be restarted: the agents. The simulator is the run's world and clock (a new one
would start the world again, and nobody would know where the box was); the recorder's end is no
end of the run (it goes on unrecorded, and ``recording_error`` says so); so neither is started
again. An exit with code 0 before the run is over is an agent stopped on purpose (SIGTERM or
SIGINT, which it takes as "stop"), and exit code 2 means bad input or a bus it cannot open,
which a restart would meet again; systemd's ``on-failure`` does not restart the first, and
``RestartPreventExitStatus=2`` keeps it from the second: so neither is restarted here either.

Pure: no clock, no process, no bus. The launcher asks :func:`decide` with the exit it saw and
the earlier ones, and does what comes back; :func:`restart_argv` is the command a restart runs.
"""

from __future__ import annotations

import signal
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, get_args

RestartPolicy = Literal["on-failure", "never"]
RESTART_POLICIES: tuple[RestartPolicy, ...] = get_args(RestartPolicy)
# on-failure: the runs the product is for survive a crashed agent (the strategy stops safely
# while one is gone, and a restarted one rejoins), and the report still lists every exit.
DEFAULT_POLICY: RestartPolicy = "on-failure"
BAD_INPUT = 2  # exit code of a process that could not read its input or open its bus


@dataclass(frozen=True)
class Limits:
    """How often, and how soon, a process is started again (systemd's names in brackets)."""

    burst: int = 3  # restarts of one process within interval_s (StartLimitBurst)
    interval_s: float = 60.0  # of wall time (StartLimitIntervalSec)
    delay_s: float = 0.1  # from the exit seen to the new start (RestartSec): small and bounded


LIMITS = Limits()


@dataclass(frozen=True)
class Exit:
    """One unplanned end of a process, as the launcher saw it."""

    process: str
    returncode: int  # as Popen reads it: -N killed by signal N, else the exit code
    wall_s: float  # when it was seen (monotonic seconds)
    sim_time_s: float  # the simulated time the run had reached


@dataclass(frozen=True)
class Restart:
    delay_s: float


@dataclass(frozen=True)
class GiveUp:
    reason: str  # one line: the process, how it ended, when


Decision = Restart | GiveUp


def how_it_ended(returncode: int) -> str:
    """``killed by SIGKILL`` or ``exited with code 1``."""
    if returncode < 0:
        try:
            return f"killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"killed by signal {-returncode}"
    return f"exited with code {returncode}"


def signal_name(returncode: int) -> str | None:
    """The signal that ended a process (``SIGKILL``), None if it exited by itself."""
    if returncode >= 0:
        return None
    try:
        return signal.Signals(-returncode).name
    except ValueError:
        return f"signal {-returncode}"


def describe(exit_: Exit) -> str:
    """``pusher_l killed by SIGKILL at sim 8.6 s``."""
    return f"{exit_.process} {how_it_ended(exit_.returncode)} at sim {exit_.sim_time_s:.1f} s"


def decide(
    policy: RestartPolicy,
    exit_: Exit,
    earlier: list[Exit],
    limits: Limits = LIMITS,
    *,
    agents: Collection[str],
) -> Decision:
    """Start ``exit_.process`` again, or end the run (and why)?

    ``earlier`` are the unplanned exits seen before this one, of any process (only those of
    the same process within ``limits.interval_s`` before this one count toward the limit);
    ``agents`` the run's robots (only an agent is restarted).
    """
    what = describe(exit_)
    if policy == "never":
        return GiveUp(f"{what} (--restart never)")
    if exit_.process not in agents:
        return GiveUp(f"{what}: only agents are restarted, the run cannot go on without it")
    if exit_.returncode == 0:
        return GiveUp(f"{what} before the run was over (stopped on purpose: not restarted)")
    if exit_.returncode == BAD_INPUT:
        return GiveUp(f"{what} (bad input or no bus: a restart would fail the same way)")
    recent = [
        e
        for e in earlier
        if e.process == exit_.process and exit_.wall_s - e.wall_s < limits.interval_s
    ]
    if len(recent) >= limits.burst:
        return GiveUp(
            f"{what}: restart limit reached ({limits.burst} restarts within "
            f"{limits.interval_s:g} s)"
        )
    return Restart(limits.delay_s)


def agents_of(argv: Mapping[str, Sequence[str]]) -> tuple[str, ...]:
    """The agents among a run's children (name -> argv after ``pushwatch``): one per robot of
    the scenario's team, each started as ``agent <id> …``."""
    return tuple(name for name, args in argv.items() if args and args[0] == "agent")


def restart_argv(
    argv: list[str],
    name: str,
    first_tick: int,
    running: Collection[str],
    agents: Sequence[str],
) -> list[str]:
    """The command line that starts agent ``name`` again: its first one, the tick it joins at,
    and the other agents that are down (not ``running``) as it starts.

    A new process knows no history: a peer it never saw alive is not gone to it, only not yet
    in sight, and it would wait for that peer's messages and never report the peer's return
    (two pushers down at once: the first back waited for its partner's state, and the
    simulator for its word that the second was back). The launcher knows who is down — in a
    planned run, by the plan's steps done so far — so it says so, and the run repeats.
    ``agents`` are the run's robots, in the team's order (:func:`agents_of`).
    """
    down = [r for r in agents if r != name and r not in running]
    return [*argv, "--first-tick", str(first_tick), *(a for r in down for a in ("--gone", r))]


__all__ = [
    "DEFAULT_POLICY",
    "LIMITS",
    "RESTART_POLICIES",
    "Decision",
    "Exit",
    "GiveUp",
    "Limits",
    "Restart",
    "RestartPolicy",
    "agents_of",
    "decide",
    "describe",
    "how_it_ended",
    "restart_argv",
    "signal_name",
]
