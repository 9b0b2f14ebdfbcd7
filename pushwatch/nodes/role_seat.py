"""A robot's seat in the role auction: the shell around agents/roles' pure ``role_tick``.

Every agent shell owns one. Per tick k, once the robot's own inputs of k are in, it asks
:meth:`RoleSeat.ready` (lockstep: every team robot's renewal of k - 1 arrived, or will not —
the robot was gone at k - 1, a fault withheld it, or a later one came), then :meth:`decide`:
``role_tick`` on the other robots' drafts of ticks before k, which returns the role the robot
acts in at k (None: none, a spare). What it says leaves at once on ``agent/<robot>/role/*``,
the renewal last; its events go out as Event messages on ``events/<robot>``.

Why the renewal settles a robot's tick: every robot says one every tick, after its other role
drafts of that tick, on one session: when it is in, so is the rest of what that robot said at
k - 1 (one sender's messages keep their order on the way). The renewal of k - 1 leaves before
the robot's command of k - 1, which the simulator had before it released tick k, so waiting for
it never waits for anything later than tick k - 1: nothing can deadlock on it. The drafts of
tick k itself, which a faster robot may have sent already, are kept for tick k + 1, so what a
robot hears for a tick never depends on timing: runs with auctions repeat bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from agents.roles.auction import (
    RoleConfig,
    RoleEvent,
    RoleInputs,
    RoleMemory,
    initial_memory,
    role_tick,
)
from agents.roles.claims import vacant
from agents.roles.drafts import Draft
from agents.roles.stations import start_stations
from agents.roles.wire import RoleMessage, from_message, key_of, to_message
from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from bus_schemas.roles import SPARE, team_roles
from bus_schemas.scenario import AgentView
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.ticks import TickBuffer, TickInputs
from pushwatch.bus.zenoh_bus import Bus
from pushwatch.nodes.agent_shell import Crew, Inbound, Membership, RunControl

# The Event kinds of the role core's events (agents/roles/auction.RoleEvent.kind).
EVENT_KINDS = {
    "took": "role_taken",
    "stepped_down": "role_stepped_down",
    "announced": "role_announced",
    "awarded": "role_awarded",
}
_KINDS: tuple[tuple[str, type[RoleMessage]], ...] = (
    ("announce", m.RoleAnnounce),
    ("bid", m.RoleBid),
    ("award", m.RoleAward),
    ("renewal", m.RoleRenewal),
)
_SEEN_KEEP = 4096  # (key, seq, tick) of drafts heard: a resent one is heard once


def role_config(view: AgentView, crew: Crew) -> RoleConfig:
    """The robot's auction configuration from its scenario: the grace in ticks of its clock."""
    me = crew.me
    return RoleConfig(
        robot=me.id,
        capabilities=frozenset(me.capabilities),
        roles=team_roles(view.roles.pushers),
        grace_ticks=max(1, round(view.roles.grace_s * view.sim.control_hz)),
        initial_role=None if me.role == SPARE else me.role,
    )


def initial_holders(crew: Crew) -> dict[str, str]:
    """role → the robot that holds it at the start (the scenario's)."""
    return {robot.role: robot.id for robot in crew.team if robot.role != SPARE}


@dataclass
class RoleSeat:
    bus: Bus
    keys: RunKeys
    inputs: TickInputs
    out: Outbox
    inbound: Inbound
    view: AgentView
    crew: Crew
    members: Membership
    on_heard: Callable[[], None] = lambda: None  # the shell's step_ready
    memory: RoleMemory | None = None  # None until the robot's first tick (a late joiner's)
    acting: str | None = None
    acted_tick: int = -1
    said_keys: tuple[str, ...] = ()  # the keys of the last tick's drafts, for a resend
    _pending: list[Draft] = field(default_factory=list)
    _seen: dict[tuple[str, int, int], None] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.me = self.crew.me.id
        self.config = role_config(self.view, self.crew)
        self.stations = start_stations(self.view)
        self.holders = initial_holders(self.crew)
        self.period_ns = 1_000_000_000 // self.view.sim.control_hz
        self.others = tuple(r for r in self.crew.robots if r != self.me)
        self.renewals: dict[str, TickBuffer[m.RoleRenewal]] = {
            robot: self.inputs.buffer(self.keys.role_renewal(robot)) for robot in self.others
        }
        self.acting = self.config.initial_role  # what it acts in until its first tick

    # ---- hearing
    def wire(self) -> None:
        for robot in self.others:
            for kind, message in _KINDS:
                key = getattr(self.keys, f"role_{kind}")(robot)
                self.bus.subscribe(key, self._handler(robot, message))

    def _handler(self, robot: str, kind: type[RoleMessage]) -> Callable[[str, bytes], None]:
        def on_message(key: str, payload: bytes) -> None:
            try:
                msg = codec.decode(kind, payload)
            except codec.DecodeError:
                self.inbound.rejected += 1
                return
            if msg.header.sender != robot:  # a robot speaks only on its own keys
                self.inbound.rejected += 1
                return
            self._hear(key, msg)

        return on_message

    def _hear(self, key: str, msg: RoleMessage) -> None:
        mark = (key, msg.header.seq, msg.header.tick)
        if mark in self._seen:  # sent again after a cut link: heard once
            return
        self._seen[mark] = None
        if len(self._seen) > _SEEN_KEEP:
            del self._seen[next(iter(self._seen))]
        draft = from_message(msg)
        self._pending.append(draft)
        if isinstance(msg, m.RoleRenewal):
            self.renewals[msg.header.sender].put(msg.header.tick, msg)
        self.on_heard()

    # ---- deciding
    def ready(self, tick: int, *, lockstep: bool) -> bool:
        """Whether every team robot's drafts of ``tick - 1`` are in or settled (lockstep).

        Nothing of the ticks before this robot joined is waited for (a restart: it was not
        there to hear it); a robot gone at ``tick - 1`` sent nothing for it."""
        joined = self.members.joined_tick
        if not lockstep or tick == 0 or (joined is not None and tick <= joined):
            return True
        return all(self._settled(robot, tick - 1) for robot in self.others)

    def _settled(self, robot: str, tick: int) -> bool:
        buffer = self.renewals[robot]
        return (
            buffer.has(tick)
            or buffer.latest_tick > tick
            or self.members.was_gone_at(robot, tick)
            or buffer.withheld(tick)
        )

    def decide(self, tick: int, pose: m.Pose2 | None) -> str | None:
        """The role this robot acts in at ``tick`` (None: none); what it says leaves now.

        Called once per tick; asked again for a tick already decided (a blind tick's retry),
        the decision stands."""
        if tick <= self.acted_tick:
            return self.acting
        memory = self.memory
        if memory is None:
            start = self.crew.me
            start_pose = m.Pose2(x_m=start.x_m, y_m=start.y_m, theta_rad=start.theta_rad)
            memory = initial_memory(self.config, self.stations, self.holders, start_pose, tick)
        heard = tuple(d for d in self._pending if d.tick < tick)
        self._pending = [d for d in self._pending if d.tick >= tick]
        out = role_tick(self.config, RoleInputs(tick, pose, heard), memory)
        self.memory, self.acting, self.acted_tick = out.memory, out.acting, tick
        self._say(tick, out.said)
        self._report(tick, out.events)
        return out.acting

    def _say(self, tick: int, said: tuple[Draft, ...]) -> None:
        stamp = tick * self.period_ns
        keys: list[str] = []
        with self.out.burst():
            for draft in said:
                key = key_of(draft, self.keys)
                self.out.put(key, to_message(draft, self.out.header(key, tick, stamp)))
                if key not in keys:
                    keys.append(key)
        self.said_keys = tuple(keys)

    def _report(self, tick: int, events: tuple[RoleEvent, ...]) -> None:
        key = self.keys.events(self.me)
        for event in events:
            kind = EVENT_KINDS.get(event.kind, f"role_{event.kind}")
            self.out.event(key, tick, tick * self.period_ns, kind, f"{event.role}: {event.detail}")

    # ---- what the robot knows of its team
    @property
    def claim_tick(self) -> int:
        """The award tick this robot holds its role by (0: the scenario's start, or none)."""
        held = None if self.memory is None else self.memory.held
        return 0 if held is None else held.claim_tick

    def claim_of(self, role: str) -> int:
        """The claim tick of ``role``'s holder as this robot knows it."""
        view = None if self.memory is None else self.memory.views.get(role)
        return 0 if view is None else view.claim_tick

    def station(self, role: str) -> m.Pose2:
        """Where ``role`` is done from as this robot knows it: its holder's newest pose."""
        view = None if self.memory is None else self.memory.views.get(role)
        return self.stations[role] if view is None else view.station

    def holder(self, role: str) -> str | None:
        """Who holds ``role`` as this robot knows it after its last tick (None: vacant)."""
        memory = self.memory
        if memory is None:
            return self.holders.get(role)
        view = memory.views.get(role)
        if view is None or vacant(view, self.acted_tick, self.config.grace_ticks):
            return None
        return view.holder

    def holds(self, robot: str, role: str) -> bool:
        return self.holder(role) == robot

    def said(self, robot: str, tick: int) -> str | None:
        """The role ``robot``'s renewal of ``tick`` said it acted in (None: none heard)."""
        buffer = self.renewals.get(robot)
        renewal = None if buffer is None else buffer.get(tick)
        return None if renewal is None else renewal.role

    def acted_in(self, robot: str, role: str, tick: int) -> bool:
        """Whether ``robot`` said it acted in ``role`` at ``tick``; True when its renewal of
        that tick has not come (a fault withheld it, it is gone, realtime): nothing then says
        it did not, and what it published for that tick settles the wait for it, as before."""
        if robot == self.me:
            return self.acting == role and self.acted_tick >= tick
        buffer = self.renewals.get(robot)
        renewal = None if buffer is None else buffer.get(tick)
        return renewal is None or renewal.role == role


@dataclass
class Shared:
    """What one robot's shells share when its process changes shell with its role
    (pushwatch/nodes/robot.py): one outbox (every key's sequence goes on: a partner would take
    numbers starting again for a restart), one membership, one run control, one seat, and the
    way to the next shell: ``hand_over(role, tick)``, the role acted in from ``tick`` on."""

    out: Outbox
    inbound: Inbound
    control: RunControl
    members: Membership
    seat: RoleSeat
    hand_over: Callable[[str | None, int], None]
