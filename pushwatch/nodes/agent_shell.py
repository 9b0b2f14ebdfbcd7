"""What the agent processes share: options, the crew, publishing, message -> core types.

An agent is one robot of the scenario's team (``pushwatch agent <id> SCENARIO``); which shell
runs it — watcher, pusher or spare — follows from the role it acts in, as the role auction
decides each tick (role_seat.py, robot.py).
"""

from __future__ import annotations

import argparse
import asyncio
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Literal, Protocol, TypeVar

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.files import ConfigError
from bus_schemas.keys import SIMULATOR, RunKeys, check_chunk
from bus_schemas.roles import pusher_role
from bus_schemas.scenario import AgentView, RobotSpec
from bus_schemas.team import find, initial_pushers, initial_watcher, robot_ids
from pushwatch.bus import process
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.zenoh_bus import Bus

S = TypeVar("S", bound=m.Message)


UNSEEN_LIMIT_S = 60.0  # an agent gives up when the simulator has been out of sight this long


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario name or TOML file (agents read only their part)")
    process.add_bus_options(parser)
    parser.add_argument(
        "--first-tick",
        type=_tick,
        default=None,
        metavar="K",
        help="join a run at tick K, or at the newest tick it sees if the run is further on "
        "(a restarted agent; default: the first tick it sees)",
    )
    parser.add_argument(
        "--gone",
        action="append",
        default=[],
        type=robot_id,
        metavar="PEER",
        help="a peer that is down as this agent starts (a restart's: the launcher says who): "
        "gone until its token comes, as if this agent had seen it go; repeatable",
    )
    parser.add_argument(
        "--unseen-limit-s",
        type=process.positive_seconds,
        default=UNSEEN_LIMIT_S,
        metavar="S",
        help="give up (exit 1) when the simulator, once seen, has been out of sight this long: "
        f"its link or ours down, or it is gone (default {UNSEEN_LIMIT_S:g})",
    )


def robot_id(text: str) -> str:
    """A robot id on a command line: one plain key chunk (the scenario's team decides)."""
    try:
        return check_chunk(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _tick(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 2**53:
        raise argparse.ArgumentTypeError("must be in 0..2**53")
    return value


@dataclass(frozen=True)
class Crew:
    """One robot's view of its team, from the scenario (AgentView): who it is, who the others
    are, and who holds the watcher's and the two pushers' roles at the start (who holds them
    later is the role auction's: role_seat.py)."""

    me: RobotSpec
    team: tuple[RobotSpec, ...]  # every robot, in the scenario's order
    watcher: str
    left: str  # pusher_1: the paper's q2, at +y of the box's rear edge
    right: str  # pusher_k (k = 2: pusher_2): q3, at -y

    @property
    def robots(self) -> tuple[str, ...]:
        return robot_ids(self.team)

    @property
    def pushers(self) -> tuple[str, str]:
        return self.left, self.right

    def spec_of(self, robot: str) -> RobotSpec:
        spec = find(self.team, robot)
        if spec is None:
            raise KeyError(f"no robot {robot!r} in the team")
        return spec


def crew_of(view: AgentView, robot: str, gone: Iterable[str] = ()) -> Crew:
    """``robot``'s crew; ConfigError (one line) when the scenario has no such robot, when a
    ``--gone`` peer is none of its team, or a role nobody holds at the start (the scenario's
    checks refuse that first, where the launcher or the simulator loaded it)."""
    team = view.team
    me = find(team, robot)
    if me is None:
        ids = ", ".join(robot_ids(team))
        raise ConfigError(f"scenario {view.name}: no robot {robot!r} in its team (robots: {ids})")
    for peer in gone:
        if find(team, peer) is None:
            raise ConfigError(f"--gone {peer}: no robot of scenario {view.name}'s team")
    watcher, (left, right) = initial_watcher(team), initial_pushers(team)
    if watcher is None or left is None or right is None:
        raise ConfigError(
            f"scenario {view.name}: the watcher, pusher_1 and pusher_2 must be held at the start"
        )
    return Crew(me, team, watcher, left, right)


def side_of(role: str, pushers: int = 2) -> Literal["left", "right"]:
    """The strategy's side of a pusher role: pusher_1 is the left (+y), pusher_k the right;
    a pusher between them has its slot instead (k_pushers.py) and is "left" for the record."""
    return "right" if role == pusher_role(pushers) else "left"


PEER_LOST, PEER_BACK = "peer_lost", "peer_back"
PEER_RESTARTED, PEER_RECONNECTED = "peer_restarted", "peer_reconnected"
_NOT_AWAITED = -2


@dataclass
class Membership:
    """Who of the team is in sight, who was lost, and when this agent itself joined the run.

    ``gone`` holds the processes seen alive and then lost: one whose token has not reached us
    yet is not gone (not waiting for it would make a lockstep run depend on timing). Lost means
    out of sight, not ended: the peer may have died, or its link (or ours) may be down.

    A peer that was lost and speaks again is told apart by the sequence numbers of what it
    says (:meth:`heard`): a restarted process numbers its messages from 0 again, one that only
    lost its link goes on where it was (what it sends again after a cut is the same message,
    the same number). ``returns`` counts, per process, the restarts; ``reconnects`` the links
    that came back.
    """

    alive: set[str] = field(default_factory=set)
    gone: set[str] = field(default_factory=set)
    returns: dict[str, int] = field(default_factory=dict)
    reconnects: dict[str, int] = field(default_factory=dict)
    joined_tick: int | None = None  # the first tick this agent handled
    # The simulator was out of sight since the last tick handled: a lockstep run may have gone on
    # without this agent (a deadline tripped), and then it joins the newest tick it sees.
    rejoin: bool = False
    heard_seq: dict[str, int] = field(default_factory=dict)  # the last seq heard, per peer
    # peers lost whose next message tells how they came back -> the last seq heard before
    unsettled: dict[str, int | None] = field(default_factory=dict)
    # per peer, its last absence: from the tick this agent was at when it went to the tick it
    # was at when it came back (None: not back yet), as told by :meth:`on_alive`'s ``tick``
    absences: dict[str, tuple[int, int | None]] = field(default_factory=dict)

    def on_alive(self, key: str, alive: bool, tick: int = 0) -> str | None:
        """Record a token change seen while this agent is at ``tick`` (the next it handles);
        returns "peer_lost" / "peer_back" when one went or came back."""
        name = key.rsplit("/", 1)[-1]
        change = None
        if alive:
            if name in self.gone:
                change = PEER_BACK
                self.absences[name] = (self.absences.get(name, (-1, None))[0], tick)
            self.alive.add(name)
            self.gone.discard(name)
        elif name in self.alive:
            self.alive.discard(name)
            self.gone.add(name)
            self.absences[name] = (tick, None)
            self.unsettled.setdefault(name, self.heard_seq.get(name))
            if name == SIMULATOR:
                self.rejoin = True
            change = PEER_LOST
        return change

    def start_gone(self, names: Iterable[str]) -> None:
        """Peers down as this agent starts (``--gone``): gone, as if it had seen them go, so that
        it does not wait for them and reports their return; their first message then says a
        new life (nothing of theirs was heard before)."""
        for name in names:
            if name not in self.alive:
                self.gone.add(name)
                self.unsettled.setdefault(name, None)
                self.absences[name] = (-1, None)

    def was_gone_at(self, name: str, tick: int) -> bool:
        """Whether ``name`` was gone while this agent was at ``tick`` (or is gone now). In
        lockstep a planned kill and restart pin both ends: the simulator holds the tick of each
        until every agent has said it saw the change, stamped with that very tick."""
        if name in self.gone:
            return True
        since, until = self.absences.get(name, (0, -1))
        return since <= tick and (until is None or tick < until)

    def awaits_word_from(self, name: str) -> bool:
        """Whether ``name`` was lost and has not spoken since (a return not yet told apart)."""
        return name in self.unsettled

    def heard(self, name: str, seq: int, tick: int | None = None) -> str | None:
        """A message from ``name`` numbered ``seq``, of ``tick`` (on the one key this agent
        reads it by).

        The first after a loss tells how the peer came back: "peer_restarted" when its numbers
        started again (lower than the last heard, or none heard before), "peer_reconnected"
        when they go on (the same as the last: a message sent again after the cut). One of a
        tick before the loss tells nothing of that: sent before it, and late (a delay held it),
        it would pass a restarted peer off as reconnected.
        """
        since = self.absences.get(name, (-1, None))[0]
        if tick is not None and tick < since and name in self.unsettled:
            return None
        before = self.unsettled.pop(name, _NOT_AWAITED)
        self.heard_seq[name] = seq
        if before == _NOT_AWAITED:
            return None
        if before is None or seq < before:
            self.returns[name] = self.returns.get(name, 0) + 1
            return PEER_RESTARTED
        self.reconnects[name] = self.reconnects.get(name, 0) + 1
        return PEER_RECONNECTED

    def next_tick(self, next_tick: int, newest_clock_tick: int) -> int:
        """The tick to handle next. Before this agent has handled any, one that joins a run
        under way — started late by hand, or restarted (after a kill from outside, its
        ``--first-tick`` may be older than the tick the run is at when it is up) — joins at the
        newest tick the clock has shown: in lockstep the simulator cannot have released a later
        tick than the one it waits on without this agent's answer, unless it was not waiting
        for it, and then the ticks before are not coming. (A planned restart's first tick is
        held until the agent is back: no later one comes first.) The same after the simulator
        was out of sight: if it went on meanwhile, the ticks missed are not coming."""
        if newest_clock_tick > next_tick and (
            self.joined_tick is None or (self.rejoin and self.joined_tick is not None)
        ):
            return newest_clock_tick
        return next_tick

    def handled(self, tick: int) -> None:
        if self.joined_tick is None:
            self.joined_tick = tick
        self.rejoin = False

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
    """The clock mode seen on the bus, and when the run is over for this agent.

    It is over when the simulator says so: its verdict (``truth/summary``) or its end notice to
    this agent (``sim/<robot>/end``, what reaches an agent that an ACL keeps from ``truth/**``);
    or when the simulator, once seen, stays out of sight for ``unseen_limit_s`` (``failure``
    then says so). Out of sight is not over: a link that is down comes back (Zenoh reconnects),
    and the run goes on.
    """

    clock: str | None = None
    finished: asyncio.Event = field(default_factory=asyncio.Event)
    period_ns: int = 0
    unseen_limit_s: float = UNSEEN_LIMIT_S
    failure: str | None = None
    _give_up: asyncio.TimerHandle | None = None

    def wire(self, bus: Bus, keys: RunKeys, inbound: Inbound, robot: str) -> None:
        # Only a message that decodes ends the run: junk on the key is counted, not obeyed.
        bus.subscribe(keys.summary, inbound.handler(m.RunSummary, lambda _s: self.finished.set()))
        bus.subscribe(keys.end(robot), inbound.handler(m.Event, self._on_end))

        def on_alive(key: str, alive: bool) -> None:
            if key.rsplit("/", 1)[-1] != SIMULATOR:
                return
            if alive:
                if self._give_up is not None:
                    self._give_up.cancel()
                    self._give_up = None
            elif self._give_up is None:
                self._give_up = bus.loop.call_later(self.unseen_limit_s, self._gave_up)

        bus.watch_alive(keys.alive(SIMULATOR), on_alive)

    def _on_end(self, event: m.Event) -> None:
        if event.source == SIMULATOR and event.kind == "run_over":
            self.finished.set()

    def _gave_up(self) -> None:
        self._give_up = None
        self.failure = f"the simulator has been out of sight for {self.unseen_limit_s:g} s"
        self.finished.set()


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
    robots: tuple[str, ...],
) -> str | None:
    """A token change: into ``members``, and an event when a robot of the team (``robots``)
    went or came back while the run goes on (at its end everyone leaves: not news). Returns the
    change, if any.

    Its own token is no peer: seen to vanish, it only says that this agent's link is down."""
    peer = key.rsplit("/", 1)[-1]
    if peer == sender:
        return None
    change = members.on_alive(key, alive, tick)
    if change is not None and peer in robots and not run_over:
        report_membership(out, keys, sender, change, peer, tick, control_hz)
    return change


def report_membership(
    out: Outbox, keys: RunKeys, sender: str, change: str, peer: str, tick: int, control_hz: int
) -> None:
    """An event when a peer is lost or comes back, stamped with the tick this agent is at:
    the recording then shows when each agent noticed (``pushwatch info``, the fault tests).
    How it came back (restarted, reconnected) is stamped with the tick of the message that
    told: when that one arrives is timing."""
    key = keys.events(sender)
    what = _WHAT[change]
    out.event(key, tick, tick * (1_000_000_000 // control_hz), change, f"{peer} {what}")


_WHAT = {
    PEER_LOST: "lost its liveliness token",
    PEER_BACK: "is back",
    PEER_RESTARTED: "restarted (its sequence numbers begin again)",
    PEER_RECONNECTED: "reconnected (its sequence numbers go on: a link came back)",
}


def report_rejections(out: Outbox, keys: RunKeys, sender: str, inbound: Inbound) -> None:
    """A last event with how many inbound messages failed validation (for the run summary)."""
    out.event(keys.events(sender), 0, 0, "rejected_messages", str(inbound.rejected))


class AgentNode(Protocol):
    """What the watcher and pusher shells have in common, for :func:`live`."""

    keys: RunKeys
    out: Outbox
    inbound: Inbound
    control: RunControl
    step_ready: OneAtATime
    crew: Crew
    # It acts at tick k on what its peers said at k - 1 (a pusher: the partner's state, the
    # perception): a fault's delay is released a tick later (faults/inbox.PUSHER_CONSUME_LAG).
    decides_from_previous_tick: bool

    def wire(self) -> None: ...


async def live(agent: AgentNode, bus: Bus, args: argparse.Namespace, name: str) -> None:
    """An agent's life on its bus: faults and link notices installed, wired, until the run is
    over for it; then its last fault events and rejection count leave before the bus closes."""
    process.install_faults(
        bus, args, name, agent.keys, on_withheld=agent.step_ready, team=agent.crew.robots,
        decides_from_previous_tick=agent.decides_from_previous_tick,
    )  # fmt: skip
    link = process.LinkNotice(name)
    bus.watch_link(link)
    agent.wire()
    await agent.control.finished.wait()
    process.flush_faults(bus)
    link.quiet = True
    if agent.control.failure is not None:
        raise process.Failed(f"{name}: {agent.control.failure}")
    report_rejections(agent.out, agent.keys, name, agent.inbound)
    await bus.settle(0.1)  # let the event leave before the session closes
