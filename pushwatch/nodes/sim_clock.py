"""The simulator's clock policy: when a tick may advance, and which command drives a robot.

* **lockstep**: the tick advances when every agent that has not ended (killed by the fault
  plan) and is responsive has answered it, or a fault settled its command (withheld: the robot
  runs on its newest command, as below). An agent whose liveliness token is out of sight is
  still waited for: it may only have lost its link, and when it is back the tick is asked
  again. A wall-clock deadline is the last resort against a hung (or long cut off) agent; when
  it trips the run is no longer deterministic, and that agent is not waited for again until it
  answers on time.
* **realtime**: the tick advances when the wall clock (× the rate) says so.

In both a robot's newest command drives it until it is older than ``COMMAND_TIMEOUT_S``, as a
real driver stops a robot whose commands time out (sim/drivers.py). In lockstep the newest
command at a tick is the same in every run: every older one was settled before the tick.

The commands and liveliness arrive through :class:`Commands` and :class:`Liveness`; both wake
the one event the lockstep wait sleeps on.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import SIMULATOR
from pushwatch.bus.ticks import TickInputs
from sim.drivers import command_drives, command_timeout_ticks

LOCKSTEP_DEADLINE_S = 10.0  # far beyond any loaded machine's tick; tripping it is a failure mode
REASK_S = 0.2  # lockstep: how often a tick is asked again of an agent back from a lost link
UNSEEN_LIMIT_S = 60.0  # no agent in sight this long ends the run

Report = Callable[[str, str], None]  # kind, detail: an event of the simulator


@dataclass
class Commands:
    """The latest wheel command per robot of the team (``robots``), and which tick it answers."""

    robots: tuple[str, ...]  # the team's ids, in the scenario's order
    latest: dict[str, m.WheelCommand] = field(default_factory=dict)
    arrived: asyncio.Event = field(default_factory=asyncio.Event)
    rejected: int = 0
    current_tick: int = 0  # the tick the simulator has published and waits on

    def on_message(self, key: str, payload: bytes) -> None:
        try:
            cmd = codec.decode(m.WheelCommand, payload)
        except codec.DecodeError:
            self.rejected += 1
            return
        robot = key.split("/")[-2]
        if cmd.robot != robot or robot not in self.robots or cmd.header.tick > self.current_tick:
            self.rejected += 1  # someone else's robot, or an answer to a tick not yet asked
            return
        previous = self.latest.get(robot)
        if previous is None or cmd.header.tick >= previous.header.tick:
            self.latest[robot] = cmd
        self.arrived.set()

    def answered(self, robot: str, tick: int) -> bool:
        cmd = self.latest.get(robot)
        return cmd is not None and cmd.header.tick >= tick


@dataclass
class Liveness:
    """The agents' liveliness tokens as the simulator sees them.

    ``alive`` holds the tokens in sight. Out of sight is not ended: an agent whose token
    vanished may have died, or its link (or the simulator's own) may be down and coming back
    (Zenoh reconnects). ``ended`` holds the agents known to be gone: killed by the fault plan,
    until it restarts them. ``returned`` the agents back in sight after a loss that have not
    answered a tick since (the lockstep clock asks them again); ``unplanned_losses`` counts the
    losses of agents not known to end (a cut link, a crash): the run's path then depended on
    when they happened. ``lost`` and ``back`` wait to be reported as events. ``robots`` is the
    team (its ids): other tokens (the recorder, a view) are tracked but are no agents.
    """

    robots: tuple[str, ...]  # the team's ids, in the scenario's order
    alive: set[str] = field(default_factory=set)
    changed: asyncio.Event = field(default_factory=asyncio.Event)
    lost: list[str] = field(default_factory=list)
    back: list[str] = field(default_factory=list)
    ended: set[str] = field(default_factory=set)
    returned: set[str] = field(default_factory=set)
    unplanned_losses: int = 0
    out_of_sight: set[str] = field(default_factory=set)  # seen, then lost, not back yet
    nobody_since: float | None = None  # since when no agent at all is in sight (monotonic s)

    def on_change(self, key: str, alive: bool) -> None:
        name = key.rsplit("/", 1)[-1]
        if name == SIMULATOR:
            return  # its own token, seen to vanish when its own link is down: no news
        if alive:
            if name in self.out_of_sight:
                self.out_of_sight.discard(name)
                self.back.append(name)
                if name in self.robots:
                    self.returned.add(name)
            self.alive.add(name)
        elif name in self.alive:
            self.alive.discard(name)
            self.out_of_sight.add(name)
            self.lost.append(name)
            if name in self.robots and name not in self.ended:
                self.unplanned_losses += 1
        if self.in_sight():
            self.nobody_since = None
        elif self.nobody_since is None:
            self.nobody_since = time.monotonic()
        self.changed.set()

    def in_sight(self) -> bool:
        """Whether any agent's token is in sight."""
        return not self.alive.isdisjoint(self.robots)

    def out_of_sight_s(self) -> float:
        """How long no agent at all has been in sight (0 while one is)."""
        return 0.0 if self.nobody_since is None else time.monotonic() - self.nobody_since

    def all_ended(self) -> bool:
        return self.ended.issuperset(self.robots)


class CommandKeyOf(Protocol):
    """Where a robot's commands come (RunKeys; with several teams, each under its team's)."""

    def command(self, robot: str) -> str: ...


class LockstepClock:
    """Advances a tick once every agent that has not ended, and is responsive, has answered it."""

    def __init__(
        self,
        commands: Commands,
        liveness: Liveness,
        inputs: TickInputs,
        keys: CommandKeyOf,
        report: Report,
        wake: asyncio.Event,
        deadline_s: float = LOCKSTEP_DEADLINE_S,
        *,
        reask: Callable[[], None] = lambda: None,
        unseen_limit_s: float = UNSEEN_LIMIT_S,
        control_period_ns: int = 100_000_000,
    ) -> None:
        self.commands = commands
        self.team = commands.robots  # in the scenario's order, as a deadline's event names them
        self.timeout_ticks = command_timeout_ticks(control_period_ns)
        self.liveness = liveness
        self.inputs = inputs
        self.keys = keys
        self.report = report
        self.deadline_s = deadline_s
        self.reask = reask  # publishes the tick in progress again (SimPublisher.reask)
        self.unseen_limit_s = unseen_limit_s
        self.tripped = False  # a deadline tripped
        self.unresponsive: set[str] = set()  # missed a deadline; not waited for
        self.wake = wake  # set by a command arriving and by a liveliness change

    @property
    def deterministic(self) -> bool:
        """No deadline tripped and no agent went out of sight unplanned: the run is its inputs'
        alone (with a cut link it depended on when the cut came and went)."""
        return not self.tripped and self.liveness.unplanned_losses == 0

    async def wait(self, tick: int) -> None:
        """Until every agent that has not ended, and is responsive, has answered ``tick``.

        An agent out of sight is waited for: it may only have lost its link. When it is back it
        may have missed the tick, or its answer may be what the cut lost: the tick is asked again
        (``reask``), every ``REASK_S`` until it answers.

        An agent that misses the deadline is not waited for again until it answers a tick on
        time, or comes back in sight after a loss (its robot is stopped meanwhile): one hung
        agent costs one deadline, not one per tick for the rest of the run. The deadline does
        not run while no agent at all is in sight (the simulator's own link is down, or
        everyone's): then the wait ends only when they are back, or after ``unseen_limit_s``
        (the run then ends, see Simulator.run).
        """
        for robot in [r for r in self.unresponsive if self.commands.answered(r, tick)]:
            self.unresponsive.discard(robot)
            self.report("agent_responsive", f"{robot} answers again at tick {tick}")
        # One that tripped the deadline out of sight and is back was cut off longer than the
        # deadline, not hung: it is waited for (and asked) again.
        for robot in [r for r in self.unresponsive if r in self.liveness.returned]:
            self.unresponsive.discard(robot)
            self.report("agent_responsive", f"{robot} is back in sight at tick {tick}")
        pending = self.pending(tick)
        if not pending:
            self._settle_returned(tick)
            return
        # One timer for the tick, not one per wake-up: the deadline only sets the same event
        # that a command or a token change sets, and is checked on each wake. Only while a link
        # is down does it move (to ask again, to wait out a cut).
        loop = asyncio.get_running_loop()
        sight = self.liveness
        deadline = loop.time() + self.deadline_s
        timer = loop.call_at(deadline, self.wake.set)
        asked_at: float | None = None
        try:
            while pending:
                now = loop.time()  # the loop's clock is time.monotonic, as nobody_since's
                wake_at = deadline
                if not sight.in_sight():
                    if sight.out_of_sight_s() >= self.unseen_limit_s:
                        return  # nobody for too long: the run ends
                    deadline = now + self.deadline_s  # a deadline is for a hung agent, not a cut
                    wake_at = now + self.unseen_limit_s - sight.out_of_sight_s()
                elif now >= deadline:
                    self.tripped = True
                    self.unresponsive.update(pending)
                    self.report(
                        "lockstep_deadline", f"tick {tick}: no command from {', '.join(pending)}"
                    )
                    return
                if not sight.returned.isdisjoint(pending):
                    if asked_at is None or now - asked_at >= REASK_S:
                        self.reask()
                        asked_at = now
                    wake_at = min(wake_at, asked_at + REASK_S)
                if wake_at != timer.when():
                    timer.cancel()
                    timer = loop.call_at(wake_at, self.wake.set)
                self.wake.clear()
                await self.wake.wait()
                pending = self.pending(tick)
        finally:
            timer.cancel()
            self._settle_returned(tick)

    def _settle_returned(self, tick: int) -> None:
        """An agent back from a loss that has answered needs asking no more."""
        answered = {r for r in self.liveness.returned if self.commands.answered(r, tick)}
        self.liveness.returned -= answered

    def pending(self, tick: int) -> list[str]:
        """The agents not ended and responsive that still owe a command for ``tick``; a command
        a fault withheld is settled (the robot stops for the tick)."""
        return [
            r
            for r in self.team
            if r not in self.liveness.ended
            and r not in self.unresponsive
            and not self.commands.answered(r, tick)
            and not self.inputs.withheld(self.keys.command(r), tick)
        ]

    def drives(self, cmd: m.WheelCommand, tick: int) -> bool:
        """The newest command drives the robot until it is older than COMMAND_TIMEOUT_S: a
        command of the tick that a fault withheld leaves the robot on the one before."""
        return command_drives(cmd.header.tick, tick, self.timeout_ticks)


class RealtimeClock:
    """Advances a tick when the wall clock × ``rate`` says so."""

    deterministic = False

    def __init__(self, control_period_ns: int, rate: float) -> None:
        self.period_s = control_period_ns / 1e9
        self.rate = rate
        self.start_wall = time.monotonic()
        self.timeout_ticks = command_timeout_ticks(control_period_ns)

    def start(self) -> None:
        self.start_wall = time.monotonic()

    async def wait(self, tick: int) -> None:
        target = self.start_wall + (tick + 1) * self.period_s / self.rate
        await asyncio.sleep(max(0.0, target - time.monotonic()))

    def drives(self, cmd: m.WheelCommand, tick: int) -> bool:
        """The newest command drives the robot until it is older than COMMAND_TIMEOUT_S."""
        return command_drives(cmd.header.tick, tick, self.timeout_ticks)
