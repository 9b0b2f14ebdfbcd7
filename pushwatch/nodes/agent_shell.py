"""What the watcher and pusher processes share: options, publishing, message -> core types."""

from __future__ import annotations

import argparse
import asyncio
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import ROBOTS, SIMULATOR, RunKeys
from pushwatch.bus import process
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.zenoh_bus import Bus

S = TypeVar("S", bound=m.Message)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario name or TOML file (agents read only their part)")
    process.add_bus_options(parser)
    parser.add_argument(
        "--first-tick",
        type=_tick,
        default=None,
        metavar="K",
        help="join a run at tick K (a restarted agent; default: the first tick it sees)",
    )


def _tick(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 2**53:
        raise argparse.ArgumentTypeError("must be in 0..2**53")
    return value


@dataclass
class Membership:
    """Who of the team is alive, who was lost, and when this agent itself joined the run.

    ``gone`` holds the processes seen alive and then lost: one whose token has not reached us
    yet is not gone (not waiting for it would make a lockstep run depend on timing).
    ``returns`` counts, per process, how often it came back after being lost (a restart).
    """

    alive: set[str] = field(default_factory=set)
    gone: set[str] = field(default_factory=set)
    returns: dict[str, int] = field(default_factory=dict)
    joined_tick: int | None = None  # the first tick this agent handled

    def on_alive(self, key: str, alive: bool) -> str | None:
        """Record a token change; returns "peer_lost" / "peer_back" when one went or came back."""
        name = key.rsplit("/", 1)[-1]
        change = None
        if alive:
            if name in self.gone:
                self.returns[name] = self.returns.get(name, 0) + 1
                change = "peer_back"
            self.alive.add(name)
            self.gone.discard(name)
        elif name in self.alive:
            self.alive.discard(name)
            self.gone.add(name)
            change = "peer_lost"
        return change

    def next_tick(self, next_tick: int, newest_clock_tick: int, told: bool) -> int:
        """The tick to handle next. Before this agent has handled any, one started late by hand
        (not ``told`` its first tick with ``--first-tick``) joins at the newest tick the clock
        has shown: in lockstep the simulator cannot have released a later tick than the first
        without this agent's answer, unless it was not waiting for it."""
        if self.joined_tick is None and not told and newest_clock_tick > next_tick:
            return newest_clock_tick
        return next_tick

    def handled(self, tick: int) -> None:
        if self.joined_tick is None:
            self.joined_tick = tick

    def rejoining(self, tick: int) -> bool:
        """True at the tick a restarted (or late) agent joins: it has no history to act on."""
        return self.joined_tick is not None and tick == self.joined_tick and tick > 0


@dataclass
class Inbound:
    """Decodes with validation; a message that fails is counted and goes no further."""

    rejected: int = 0
    kinds: dict[str, int] = field(default_factory=dict)

    def handler(self, kind: type[S], use: Callable[[S], None]) -> Callable[[str, bytes], None]:
        def on_message(_key: str, payload: bytes) -> None:
            try:
                msg = codec.decode(kind, payload)
            except codec.DecodeError:
                self.rejected += 1
                return
            use(msg)

        return on_message


@dataclass
class RunControl:
    """The clock mode seen on the bus, and when the run is over for this agent."""

    clock: str | None = None
    finished: asyncio.Event = field(default_factory=asyncio.Event)
    period_ns: int = 0

    def wire(self, bus: Bus, keys: RunKeys, inbound: Inbound) -> None:
        # Only a summary that decodes ends the run: junk on the key is counted, not obeyed.
        bus.subscribe(keys.summary, inbound.handler(m.RunSummary, lambda _s: self.finished.set()))

        def on_alive(key: str, alive: bool) -> None:
            if key.rsplit("/", 1)[-1] == SIMULATOR and not alive:
                self.finished.set()  # the simulator is gone: nothing left to drive

        bus.watch_alive(keys.alive(SIMULATOR), on_alive)


def publish_stop(out: Outbox, key: str, robot: str, tick: int, control_hz: int) -> None:
    """Wheels 0 for a tick the agent cannot see (fail safe, inside the paper's constraint)."""
    stamp = tick * (1_000_000_000 // control_hz)
    out.put(
        key,
        m.WheelCommand(
            header=out.header(key, tick, stamp), robot=robot, phi_l_radps=0.0, phi_r_radps=0.0
        ),
    )


class OneAtATime:
    """Calls ``body`` unless a call is already under way: a message released while it runs (a
    held one handed on, a withheld notice) re-enters here, and the running loop goes on with it.
    """

    def __init__(self, body: Callable[[], None]) -> None:
        self._body = body
        self._running = False

    def __call__(self) -> None:
        if self._running:
            return
        self._running = True
        try:
            self._body()
        finally:
            self._running = False


def track_peer(
    members: Membership,
    key: str,
    alive: bool,
    *,
    out: Outbox,
    keys: RunKeys,
    sender: str,
    tick: int,
    control_hz: int,
    run_over: bool,
) -> None:
    """A token change: into ``members``, and an event when a robot went or came back while the
    run goes on (at its end everyone leaves: not news)."""
    change = members.on_alive(key, alive)
    peer = key.rsplit("/", 1)[-1]
    if change is not None and peer in ROBOTS and not run_over:
        report_membership(out, keys, sender, change, peer, tick, control_hz)


def report_membership(
    out: Outbox, keys: RunKeys, sender: str, change: str, peer: str, tick: int, control_hz: int
) -> None:
    """An event when a peer is lost or comes back, stamped with the tick this agent is at:
    the recording then shows when each agent noticed (``pushwatch info``, the fault tests)."""
    key = keys.events(sender)
    what = "lost its liveliness token" if change == "peer_lost" else "is back"
    out.event(key, tick, tick * (1_000_000_000 // control_hz), change, f"{peer} {what}")


def report_rejections(out: Outbox, keys: RunKeys, sender: str, inbound: Inbound) -> None:
    """A last event with how many inbound messages failed validation (for the run summary)."""
    out.event(keys.events(sender), 0, 0, "rejected_messages", str(inbound.rejected))
