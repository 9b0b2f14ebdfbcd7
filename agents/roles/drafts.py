"""What a robot's role core hears and says: the four role messages without their headers.

``sender`` and ``tick`` are the header's (who published it, at which tick); the shell's
Sequencer adds seq and stamp when a draft leaves (agents/roles/wire.py). Tuples, not lists,
so that drafts are hashable and compare by value.
"""

from __future__ import annotations

from dataclasses import dataclass

from bus_schemas.messages import Pose2


@dataclass(frozen=True)
class Announce:
    sender: str
    tick: int
    auction_tick: int
    close_tick: int
    stations: tuple[tuple[str, Pose2], ...]  # (role, station), in the order roles are filled

    @property
    def key(self) -> tuple[int, str]:
        """Of two auctions for one role, the smaller key goes on."""
        return (self.auction_tick, self.sender)

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(role for role, _ in self.stations)


@dataclass(frozen=True)
class Bid:
    sender: str
    tick: int
    announcer: str
    auction_tick: int
    costs: tuple[tuple[str, float], ...]  # (role, cost)


@dataclass(frozen=True)
class Award:
    sender: str
    tick: int
    auction_tick: int
    award_tick: int
    grants: tuple[tuple[str, str], ...]  # (role, robot)


@dataclass(frozen=True)
class Renewal:
    sender: str
    tick: int
    role: str  # bus_schemas.roles.SPARE: holds none
    claim_tick: int
    pose: Pose2


Draft = Announce | Bid | Award | Renewal
# The order a tick's drafts are taken in: what a robot holds, then what was awarded, then
# auctions and their bids. Within a kind: by sender and tick, so arrival order never matters.
KIND_ORDER: dict[type[Draft], int] = {Renewal: 0, Award: 1, Announce: 2, Bid: 3}


def canonical(drafts: tuple[Draft, ...] | list[Draft]) -> list[Draft]:
    """``drafts`` in the order the core takes them, whatever order they arrived in."""
    return sorted(drafts, key=lambda d: (KIND_ORDER[type(d)], d.sender, d.tick, repr(d)))
