"""Roles over time, from a recording's role messages (``agent/<robot>/role/*``; issue 14).

Nobody's word but the messages':

* **tenures**: who acted in which role from when to when — each robot's renewals, every tick,
  say what it acts in (``spare``: none); a run of consecutive ticks in one role (by one claim)
  is one tenure, from its first renewal to its last. A robot killed for good simply stops;
* **auctions**: each ``RoleAnnounce`` — who opened it, for which roles, when it closes;
* **awards**: each ``RoleAward`` — the grants, or none ("no bidder");
* **hand-overs**: a role whose tenure starts by an award (claim tick > 0): who had it before
  (the previous tenure of that role), who has it now, the award tick and the first tick the new
  holder acted in it.

Pure: typed messages in, a :class:`RolesTimeline` out (times in seconds of simulation).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

from bus_schemas import messages as m
from bus_schemas.roles import SPARE

RoleMessage = m.RoleRenewal | m.RoleAnnounce | m.RoleAward


@dataclass(frozen=True, slots=True)
class Tenure:
    role: str
    robot: str
    claim_tick: int  # the award it holds the role by (0: the scenario's start)
    from_tick: int
    to_tick: int  # its last renewal in the role


@dataclass(frozen=True, slots=True)
class Auction:
    tick: int
    announcer: str
    roles: tuple[str, ...]
    close_tick: int


@dataclass(frozen=True, slots=True)
class Award:
    tick: int
    announcer: str
    auction_tick: int
    grants: tuple[tuple[str, str], ...]  # (role, robot); empty: no bidder


@dataclass(frozen=True, slots=True)
class HandOver:
    role: str
    before: str | None  # the previous holder (None: nobody held it before in the recording)
    after: str
    award_tick: int
    acting_tick: int  # the new holder's first renewal in the role


@dataclass(frozen=True)
class RolesTimeline:
    control_hz: float
    tenures: list[Tenure] = field(default_factory=list)
    auctions: list[Auction] = field(default_factory=list)
    awards: list[Award] = field(default_factory=list)
    hand_overs: list[HandOver] = field(default_factory=list)

    def s(self, tick: int) -> float:
        return round(tick / self.control_hz, 3)

    def as_dict(self) -> dict[str, Any]:
        """For ``analysis.json``: every entry with its ticks also in seconds (``*_s``)."""

        def timed(item: Any) -> dict[str, Any]:
            out = asdict(item)
            for key in [k for k in out if k.endswith("tick")]:
                out[key.removesuffix("tick") + "s"] = self.s(out[key])
            return out

        return {
            "tenures": [timed(t) for t in self.tenures],
            "auctions": [timed(a) for a in self.auctions],
            "awards": [timed(a) for a in self.awards],
            "hand_overs": [timed(h) for h in self.hand_overs],
        }

    def lines(self) -> list[str]:
        """One line per happening, in time order: the summary's roles timeline."""
        rows: list[tuple[int, int, str]] = []
        for t in self.tenures:
            end = f"{self.s(t.to_tick):.1f} s"
            rows.append((t.from_tick, 0, f"{t.robot} holds {t.role} until {end}"))
        for a in self.auctions:
            what = ", ".join(a.roles)
            rows.append(
                (a.tick, 1, f"{a.announcer} announces {what} (closes {self.s(a.close_tick):.1f} s)")
            )
        for w in self.awards:
            grants = ", ".join(f"{role} to {robot}" for role, robot in w.grants) or "no bidder"
            rows.append((w.tick, 2, f"{w.announcer} awards: {grants}"))
        for h in self.hand_overs:
            before = h.before or "nobody"
            rows.append((h.acting_tick, 3, f"hand-over of {h.role}: {before} → {h.after}"))
        return [f"{self.s(tick):6.1f} s  {text}" for tick, _, text in sorted(rows)]


def roles_timeline(messages: Iterable[RoleMessage], control_hz: float) -> RolesTimeline:
    """The roles timeline of a run's role messages (any order; duplicates count once)."""
    renewals: dict[str, dict[int, m.RoleRenewal]] = {}
    auctions: dict[tuple[int, str], Auction] = {}
    awards: dict[tuple[int, str], Award] = {}
    for msg in messages:
        h = msg.header
        if isinstance(msg, m.RoleRenewal):
            renewals.setdefault(msg.robot, {})[h.tick] = msg
        elif isinstance(msg, m.RoleAnnounce):
            roles = tuple(s.role for s in msg.stations)
            auctions[(msg.auction_tick, h.sender)] = Auction(
                msg.auction_tick, h.sender, roles, msg.close_tick
            )
        else:
            grants = tuple((g.role, g.robot) for g in msg.grants)
            awards[(msg.award_tick, h.sender)] = Award(
                msg.award_tick, h.sender, msg.auction_tick, grants
            )
    tenures = sorted(
        (t for robot in sorted(renewals) for t in _tenures(robot, renewals[robot])),
        key=lambda t: (t.from_tick, t.role, t.robot),
    )
    return RolesTimeline(
        control_hz=control_hz,
        tenures=tenures,
        auctions=[auctions[k] for k in sorted(auctions)],
        awards=[awards[k] for k in sorted(awards)],
        hand_overs=_hand_overs(tenures),
    )


def _tenures(robot: str, by_tick: dict[int, m.RoleRenewal]) -> list[Tenure]:
    """The robot's runs of consecutive renewals in one role by one claim (spares left out)."""
    out: list[Tenure] = []
    current: Tenure | None = None
    for tick in sorted(by_tick):
        r = by_tick[tick]
        # One claim is one holding, also across ticks with no renewal recorded (a freeze, a
        # restart that took its start role back: claim 0 again).
        same = current is not None and (current.role, current.claim_tick) == (r.role, r.claim_tick)
        if current is not None and same:
            current = Tenure(current.role, robot, current.claim_tick, current.from_tick, tick)
            continue
        if current is not None:
            out.append(current)
        current = None if r.role == SPARE else Tenure(r.role, robot, r.claim_tick, tick, tick)
    if current is not None:
        out.append(current)
    return out


def _hand_overs(tenures: list[Tenure]) -> list[HandOver]:
    """Each tenure won by an award, with the role's previous holder."""
    out: list[HandOver] = []
    last: dict[str, Tenure] = {}
    for t in tenures:  # in order of their start
        before = last.get(t.role)
        if t.claim_tick > 0 and (before is None or before.robot != t.robot):
            out.append(
                HandOver(
                    t.role, before.robot if before else None, t.robot, t.claim_tick, t.from_tick
                )
            )
        if before is None or t.to_tick >= before.to_tick:
            last[t.role] = t
    return out


__all__ = ["Auction", "Award", "HandOver", "RolesTimeline", "Tenure", "roles_timeline"]
