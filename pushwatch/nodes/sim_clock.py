"""The simulator's clock policy: when a tick may advance, and which command drives a robot.

* **lockstep**: the tick advances when every agent that is alive (liveliness) and responsive
  has answered it, or a fault settled its command (withheld: the robot stops for the tick). A
  wall-clock deadline is the last resort against a hung agent; when it trips the run is no
  longer deterministic, and that agent is not waited for again until it answers on time. Only
  the command *of the tick* drives a robot.
* **realtime**: the tick advances when the wall clock (× the rate) says so; a robot's newest
  command drives it until it is older than ``COMMAND_TIMEOUT_S``, as a real driver stops a
  robot whose commands time out.

The commands and liveliness arrive through :class:`Commands` and :class:`Liveness`; both wake
the one event the lockstep wait sleeps on.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import ROBOTS, RunKeys
from pushwatch.bus.ticks import TickInputs

LOCKSTEP_DEADLINE_S = 10.0  # far beyond any loaded machine's tick; tripping it is a failure mode
COMMAND_TIMEOUT_S = 0.5  # realtime: a robot whose last command is older than this is stopped

Report = Callable[[str, str], None]  # kind, detail: an event of the simulator


@dataclass
class Commands:
    """The latest wheel command per robot, and which tick it answers."""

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
        if cmd.robot != robot or robot not in ROBOTS or cmd.header.tick > self.current_tick:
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
    alive: set[str] = field(default_factory=set)
    changed: asyncio.Event = field(default_factory=asyncio.Event)
    lost: list[str] = field(default_factory=list)

    def on_change(self, key: str, alive: bool) -> None:
        name = key.rsplit("/", 1)[-1]
        if alive:
            self.alive.add(name)
        elif name in self.alive:
            self.alive.discard(name)
            self.lost.append(name)
        self.changed.set()


class LockstepClock:
    """Advances a tick once every live, responsive agent has answered it."""

    def __init__(
        self,
        commands: Commands,
        liveness: Liveness,
        inputs: TickInputs,
        keys: RunKeys,
        report: Report,
        wake: asyncio.Event,
        deadline_s: float = LOCKSTEP_DEADLINE_S,
    ) -> None:
        self.commands = commands
        self.liveness = liveness
        self.inputs = inputs
        self.keys = keys
        self.report = report
        self.deadline_s = deadline_s
        self.deterministic = True  # until a deadline trips
        self.unresponsive: set[str] = set()  # missed a deadline; not waited for
        self.wake = wake  # set by a command arriving and by a liveliness change

    async def wait(self, tick: int) -> None:
        """Until every live, responsive agent has answered ``tick``.

        An agent that misses the deadline is not waited for again until it answers a tick on
        time (its robot is stopped meanwhile): one hung agent costs one deadline, not one per
        tick for the rest of the run.
        """
        for robot in [r for r in self.unresponsive if self.commands.answered(r, tick)]:
            self.unresponsive.discard(robot)
            self.report("agent_responsive", f"{robot} answers again at tick {tick}")
        pending = self.pending(tick)
        if not pending:
            return
        # One timer for the tick, not one per wake-up: the deadline only sets the same event
        # that a command or a token change sets, and is checked on each wake.
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.deadline_s
        timer = loop.call_at(deadline, self.wake.set)
        try:
            while pending:
                if loop.time() >= deadline:
                    self.deterministic = False
                    self.unresponsive.update(pending)
                    self.report(
                        "lockstep_deadline", f"tick {tick}: no command from {', '.join(pending)}"
                    )
                    return
                self.wake.clear()
                await self.wake.wait()
                pending = self.pending(tick)
        finally:
            timer.cancel()

    def pending(self, tick: int) -> list[str]:
        """The live, responsive agents that still owe a command for ``tick``; a command a fault
        withheld is settled (the robot stops for the tick)."""
        return [
            r
            for r in ROBOTS
            if r in self.liveness.alive
            and r not in self.unresponsive
            and not self.commands.answered(r, tick)
            and not self.inputs.withheld(self.keys.command(r), tick)
        ]

    def drives(self, cmd: m.WheelCommand, tick: int) -> bool:
        """Only the command of the tick drives the robot."""
        return cmd.header.tick == tick


class RealtimeClock:
    """Advances a tick when the wall clock × ``rate`` says so."""

    deterministic = False

    def __init__(self, control_period_ns: int, rate: float) -> None:
        self.period_s = control_period_ns / 1e9
        self.rate = rate
        self.start_wall = time.monotonic()
        self.timeout_ticks = max(1, round(COMMAND_TIMEOUT_S * 1e9 / control_period_ns))

    def start(self) -> None:
        self.start_wall = time.monotonic()

    async def wait(self, tick: int) -> None:
        target = self.start_wall + (tick + 1) * self.period_s / self.rate
        await asyncio.sleep(max(0.0, target - time.monotonic()))

    def drives(self, cmd: m.WheelCommand, tick: int) -> bool:
        """The newest command drives the robot until it is older than COMMAND_TIMEOUT_S."""
        return tick - cmd.header.tick <= self.timeout_ticks
