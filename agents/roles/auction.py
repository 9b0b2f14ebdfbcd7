"""One robot's role allocation for one tick: ``role_tick(config, inputs, memory)``.

Every robot runs this on what it heard (the other robots' role drafts of earlier ticks, and
its own of the tick before: everything takes the same one-tick path), in this order:

1. **Hear**: renewals and awards update the views (claims.py); announcements open auctions;
   bids for this robot's own auction are kept.
2. **Step down**: a renewal of this robot's role by another robot with a claim that stands
   (earlier award tick, then lower id) ends its holding at once: it does not act in the role
   this tick. After a partition heals each holder hears the other's renewal one tick later, so
   two robots act in one role for at most that one tick.
3. **Take**: a free robot awarded a role (the earliest award, then the first role in the fill
   order) takes it unless a claim that stands is known; it acts in it from this tick. A robot
   that joined late (a restart) first listens ``listen_ticks``, then takes its initial role only
   if nobody renews it.
4. **Announce**: roles vacant (holder silent for more than the grace period) and in no open
   auction are announced, with their stations (the last holder's last pose), at most every
   ``retry_ticks`` each; of two auctions for a role the one with the smaller (auction tick,
   announcer) goes on, and the other announcer drops the role from its own.
5. **Bid**: a free robot bids once in each open auction it hears, its cost (fitness.py) for
   each announced role it is able to hold.
6. **Award**: at its close tick the announcer grants each of its still-vacant roles, in the
   fill order, to the bidder of least cost not granted yet (ties: the lower id).
7. **Renew**: every robot says every tick what it acts in (or spare) and by which claim.

The grace period (scenario ``[roles] grace_s``, 4 s by default) outlasts every way a robot
comes back — a planned restart 2 s out, an unplanned one (1.0–1.4 s measured, ~2 s loaded), a
3 s link cut (back 0.18 s after it) — so a robot that returns finds its role still its own,
and a robot lost for good is replaced 4 s after its last renewal: the team, stopped 2 s after
the loss by its stale-data limits, waits 2 s more. Same inputs ⇒ same outputs: every draft is
stamped with ticks, taken in a canonical order (drafts.canonical), ties broken by robot id.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType

from agents.roles.claims import View, claim_stands, observed, vacant
from agents.roles.drafts import Announce, Award, Bid, Draft, Renewal, canonical
from agents.roles.fitness import TURN_COST_M_PER_RAD, cost
from bus_schemas.messages import Pose2
from bus_schemas.roles import SPARE, needed_capability

# Bids of the tick after the announcement are heard one tick later: the earliest close.
BID_WINDOW_TICKS = 2
# A vacant role nobody took (no bidder, or a grant declined) is announced again this often.
RETRY_TICKS = 10
# A late joiner hears the renewals of this many ticks before it claims anything.
LISTEN_TICKS = 3


@dataclass(frozen=True)
class RoleConfig:
    robot: str
    capabilities: frozenset[str]
    roles: tuple[str, ...]  # the team's roles in the order vacancies are filled
    grace_ticks: int
    initial_role: str | None = None
    bid_window_ticks: int = BID_WINDOW_TICKS
    retry_ticks: int = RETRY_TICKS
    listen_ticks: int = LISTEN_TICKS
    turn_cost_m_per_rad: float = TURN_COST_M_PER_RAD

    def able(self, role: str) -> bool:
        return needed_capability(role) in self.capabilities


@dataclass(frozen=True)
class Held:
    role: str
    claim_tick: int


@dataclass(frozen=True)
class RoleMemory:
    views: Mapping[str, View]
    held: Held | None
    pose: Pose2
    auctions: Mapping[tuple[int, str], Announce] = field(default_factory=dict)  # open, known
    own: Announce | None = None  # the auction this robot runs
    bids: Mapping[str, Bid] = field(default_factory=dict)  # for ``own``, by bidder
    bid_in: frozenset[tuple[int, str]] = frozenset()
    announced: Mapping[str, int] = field(default_factory=dict)  # role → last announced tick
    echo: tuple[Draft, ...] = ()  # what this robot said last tick: heard by itself now
    listen_until: int = 0
    initial_pending: bool = False  # a late joiner that may still take its initial role


@dataclass(frozen=True)
class RoleInputs:
    tick: int
    pose: Pose2 | None  # the robot's own newest pose (None: none this tick)
    heard: tuple[Draft, ...]  # the other robots' drafts delivered for this tick


@dataclass(frozen=True)
class RoleEvent:
    kind: str  # took, stepped_down, announced, awarded
    role: str
    detail: str


@dataclass(frozen=True)
class RoleOutput:
    memory: RoleMemory
    acting: str | None  # the role to act in this tick; None: a spare (wait, do not act)
    said: tuple[Draft, ...]
    events: tuple[RoleEvent, ...] = ()


def initial_memory(
    config: RoleConfig,
    stations: Mapping[str, Pose2],
    holders: Mapping[str, str],
    start_pose: Pose2,
    first_tick: int = 0,
) -> RoleMemory:
    """The memory of a robot joining at ``first_tick``: at 0 the scenario's initial roles
    (``holders``: role → robot) stand, each by claim 0; a late joiner (a restart) knows nobody
    and listens first, holding nothing."""
    silent = first_tick - config.grace_ticks - 1
    if first_tick == 0:
        views = {
            role: View(holders.get(role), 0, 0 if role in holders else silent, stations[role])
            for role in config.roles
        }
        held = Held(config.initial_role, 0) if config.initial_role else None
        return RoleMemory(views=views, held=held, pose=start_pose)
    views = {role: View(None, 0, silent, stations[role]) for role in config.roles}
    return RoleMemory(
        views=views,
        held=None,
        pose=start_pose,
        listen_until=first_tick + config.listen_ticks,
        initial_pending=config.initial_role is not None,
    )


@dataclass
class _Tick:
    """The tick being decided: the memory's parts as they change (local to role_tick)."""

    config: RoleConfig
    tick: int
    pose: Pose2
    views: dict[str, View]
    held: Held | None
    auctions: dict[tuple[int, str], Announce]
    own: Announce | None
    bids: dict[str, Bid]
    bid_in: set[tuple[int, str]]
    announced: dict[str, int]
    listening: bool
    initial_pending: bool
    granted: list[tuple[int, int, str]] = field(default_factory=list)  # (award tick, order, role)
    rivals: list[Renewal] = field(default_factory=list)
    said: list[Draft] = field(default_factory=list)
    events: list[RoleEvent] = field(default_factory=list)

    def observe(self, role: str, holder: str, claim: int, heard: int, at: Pose2 | None) -> None:
        if role in self.views:
            self.views[role] = observed(
                self.views[role],
                holder,
                claim,
                heard,
                at,
                tick=self.tick,
                grace_ticks=self.config.grace_ticks,
            )

    def is_vacant(self, role: str) -> bool:
        return vacant(self.views[role], self.tick, self.config.grace_ticks)


def role_tick(config: RoleConfig, inputs: RoleInputs, memory: RoleMemory) -> RoleOutput:
    """One tick of role allocation (the module's docstring has the rules)."""
    t = _start(config, inputs, memory)
    heard = [d for d in inputs.heard if d.sender != config.robot]
    for draft in canonical([*heard, *memory.echo]):
        _hear(t, draft)
    _step_down(t)
    _take(t)
    if not t.listening:
        _mind_own_auction(t)
        _announce(t)
        _bid(t)
    _close(t)
    held = t.held
    if held is not None:  # its own view of its role is always fresh
        t.views[held.role] = View(config.robot, held.claim_tick, t.tick, t.pose)
    renewal = Renewal(
        sender=config.robot,
        tick=t.tick,
        role=held.role if held else SPARE,
        claim_tick=held.claim_tick if held else 0,
        pose=t.pose,
    )
    t.said.append(renewal)
    return RoleOutput(
        memory=_end(t, memory),
        acting=held.role if held else None,
        said=tuple(t.said),
        events=tuple(t.events),
    )


def _start(config: RoleConfig, inputs: RoleInputs, memory: RoleMemory) -> _Tick:
    tick = inputs.tick
    # Auctions past their close and the award's way back are over, awarded or not.
    auctions = {
        key: a
        for key, a in memory.auctions.items()
        if tick <= a.close_tick + config.bid_window_ticks
    }
    return _Tick(
        config=config,
        tick=tick,
        pose=inputs.pose if inputs.pose is not None else memory.pose,
        views=dict(memory.views),
        held=memory.held,
        auctions=auctions,
        own=memory.own,
        bids=dict(memory.bids),
        bid_in={key for key in memory.bid_in if key in auctions},
        announced=dict(memory.announced),
        listening=tick < memory.listen_until,
        initial_pending=memory.initial_pending,
    )


def _end(t: _Tick, memory: RoleMemory) -> RoleMemory:
    return replace(
        memory,
        views=MappingProxyType(t.views),
        held=t.held,
        pose=t.pose,
        auctions=MappingProxyType(t.auctions),
        own=t.own,
        bids=MappingProxyType(t.bids),
        bid_in=frozenset(t.bid_in),
        announced=MappingProxyType(t.announced),
        echo=tuple(t.said),
        initial_pending=t.initial_pending,
    )


# ---------------------------------------------------------------- 1. hear


def _hear(t: _Tick, draft: Draft) -> None:
    me = t.config.robot
    if isinstance(draft, Renewal):
        if draft.role != SPARE:
            t.observe(draft.role, draft.sender, draft.claim_tick, draft.tick, draft.pose)
            if draft.sender != me:
                t.rivals.append(draft)
    elif isinstance(draft, Award):
        t.auctions.pop((draft.auction_tick, draft.sender), None)
        for role, robot in draft.grants:
            t.observe(role, robot, draft.award_tick, draft.award_tick, None)
            if robot == me and role in t.views:
                t.granted.append((draft.award_tick, t.config.roles.index(role), role))
    elif isinstance(draft, Announce):
        if t.tick <= draft.close_tick:
            t.auctions[draft.key] = draft
    elif t.own is not None and (draft.auction_tick, draft.announcer) == t.own.key:
        t.bids[draft.sender] = draft


# ---------------------------------------------------------------- 2. step down, 3. take


def _step_down(t: _Tick) -> None:
    held = t.held
    if held is None:
        return
    mine = (held.claim_tick, t.config.robot)
    for rival in t.rivals:
        if rival.role == held.role and claim_stands((rival.claim_tick, rival.sender), mine):
            t.held = None
            t.events.append(
                RoleEvent(
                    "stepped_down",
                    held.role,
                    f"{rival.sender} holds it by an award of tick {rival.claim_tick} "
                    f"(this robot's: tick {held.claim_tick})",
                )
            )
            return


def _take(t: _Tick) -> None:
    if t.held is not None or t.listening:
        return
    me = t.config.robot
    for award_tick, _, role in sorted(t.granted):
        if t.views[role].holder == me and t.config.able(role):
            _hold(t, Held(role, award_tick), f"awarded at tick {award_tick}")
            return
    initial = t.config.initial_role
    if t.initial_pending and initial is not None:
        t.initial_pending = False
        if t.is_vacant(initial) or t.views[initial].holder == me:
            _hold(t, Held(initial, 0), "its initial role, renewed by nobody while it listened")


def _hold(t: _Tick, held: Held, why: str) -> None:
    t.held = held
    t.views[held.role] = View(t.config.robot, held.claim_tick, t.tick, t.pose)
    t.events.append(RoleEvent("took", held.role, why))


# ---------------------------------------------------------------- 4. announce


def _mind_own_auction(t: _Tick) -> None:
    """Drop from this robot's open auction each role a better auction also holds."""
    own = t.own
    if own is None:
        return
    kept = tuple(
        (role, station)
        for role, station in own.stations
        if not any(a.key < own.key and role in a.roles for a in t.auctions.values())
    )
    if kept != own.stations:
        t.own = replace(own, stations=kept) if kept else None
        if not kept:
            t.auctions.pop(own.key, None)
            t.bids.clear()


def _announce(t: _Tick) -> None:
    if t.own is not None:
        return
    covered = {role for a in t.auctions.values() for role in a.roles}
    roles = [
        role
        for role in t.config.roles
        if t.is_vacant(role)
        and role not in covered
        and t.tick - t.announced.get(role, -math.inf) >= t.config.retry_ticks
    ]
    if not roles:
        return
    announce = Announce(
        sender=t.config.robot,
        tick=t.tick,
        auction_tick=t.tick,
        close_tick=t.tick + t.config.bid_window_ticks,
        stations=tuple((role, t.views[role].station) for role in roles),
    )
    t.own = announce
    t.auctions[announce.key] = announce
    t.bids.clear()
    for role in roles:
        t.announced[role] = t.tick
    t.said.append(announce)
    t.events.append(RoleEvent("announced", ",".join(roles), f"closes at {announce.close_tick}"))


# ---------------------------------------------------------------- 5. bid, 6. award


def _bid(t: _Tick) -> None:
    if t.held is not None:
        return
    for key in sorted(t.auctions):
        auction = t.auctions[key]
        if key in t.bid_in or t.tick >= auction.close_tick:
            continue
        t.bid_in.add(key)
        costs = tuple(
            (role, cost(t.pose, station, t.config.turn_cost_m_per_rad))
            for role, station in auction.stations
            if t.config.able(role)
        )
        if costs:
            t.said.append(Bid(t.config.robot, t.tick, auction.sender, auction.auction_tick, costs))


def _close(t: _Tick) -> None:
    own = t.own
    if own is None or t.tick < own.close_tick:
        return
    grants = grant(
        [role for role in own.roles if t.is_vacant(role)], list(t.bids.values()), t.config.roles
    )
    t.said.append(Award(t.config.robot, t.tick, own.auction_tick, t.tick, tuple(grants)))
    t.events.append(
        RoleEvent(
            "awarded",
            ",".join(own.roles),
            ", ".join(f"{role} to {robot}" for role, robot in grants) or "no bidder",
        )
    )
    t.own = None
    t.auctions.pop(own.key, None)
    t.bids.clear()


def grant(roles: list[str], bids: list[Bid], order: tuple[str, ...]) -> list[tuple[str, str]]:
    """Each role (in the fill ``order``) to the bidder of least cost for it not granted yet;
    ties to the lower robot id. Pure and order-free in ``bids``: every announcer grants alike."""
    costs = {(b.sender, role): c for b in bids for role, c in b.costs}
    granted: list[tuple[str, str]] = []
    taken: set[str] = set()
    for role in sorted(roles, key=order.index):
        offers = sorted(
            (c, robot) for (robot, r), c in costs.items() if r == role and robot not in taken
        )
        if offers:
            robot = offers[0][1]
            taken.add(robot)
            granted.append((role, robot))
    return granted
