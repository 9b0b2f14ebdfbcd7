"""Role drafts to and from the contract's messages (bus_schemas.messages): what a shell
publishes on ``agent/<robot>/role/*`` and what it hands the core from there."""

from __future__ import annotations

from agents.roles.drafts import Announce, Award, Bid, Draft, Renewal
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys

RoleMessage = m.RoleAnnounce | m.RoleBid | m.RoleAward | m.RoleRenewal


def to_message(draft: Draft, header: m.Header) -> RoleMessage:
    """The message of a draft; ``header`` is the shell's (its Sequencer's), of ``draft.tick``."""
    if isinstance(draft, Announce):
        return m.RoleAnnounce(
            header=header,
            auction_tick=draft.auction_tick,
            close_tick=draft.close_tick,
            stations=[m.RoleStation(role=r, station=s) for r, s in draft.stations],
        )
    if isinstance(draft, Bid):
        return m.RoleBid(
            header=header,
            robot=draft.sender,
            announcer=draft.announcer,
            auction_tick=draft.auction_tick,
            costs=[m.RoleCost(role=r, cost_m=c) for r, c in draft.costs],
        )
    if isinstance(draft, Award):
        return m.RoleAward(
            header=header,
            announcer=draft.sender,
            auction_tick=draft.auction_tick,
            award_tick=draft.award_tick,
            grants=[m.RoleGrant(role=r, robot=robot) for r, robot in draft.grants],
        )
    return m.RoleRenewal(
        header=header,
        robot=draft.sender,
        role=draft.role,
        claim_tick=draft.claim_tick,
        pose=draft.pose,
    )


def from_message(msg: RoleMessage) -> Draft:
    """The draft a received message says; sender and tick from its header."""
    sender, tick = msg.header.sender, msg.header.tick
    if isinstance(msg, m.RoleAnnounce):
        stations = tuple((s.role, s.station) for s in msg.stations)
        return Announce(sender, tick, msg.auction_tick, msg.close_tick, stations)
    if isinstance(msg, m.RoleBid):
        costs = tuple((c.role, c.cost_m) for c in msg.costs)
        return Bid(sender, tick, msg.announcer, msg.auction_tick, costs)
    if isinstance(msg, m.RoleAward):
        grants = tuple((g.role, g.robot) for g in msg.grants)
        return Award(sender, tick, msg.auction_tick, msg.award_tick, grants)
    return Renewal(sender, tick, msg.role, msg.claim_tick, msg.pose)


def key_of(draft: Draft, keys: RunKeys) -> str:
    """Where the draft's robot publishes it."""
    if isinstance(draft, Announce):
        return keys.role_announce(draft.sender)
    if isinstance(draft, Bid):
        return keys.role_bid(draft.sender)
    if isinstance(draft, Award):
        return keys.role_award(draft.sender)
    return keys.role_renewal(draft.sender)
