"""Roles in the Foxglove scene (issue 14): who acts in what at a scene's tick, which auctions are
open, what was just awarded and who just took a role over. Pure.

The scene of tick k shows role messages of ticks before k only, like the perception it shows
(scene.py): a robot's renewal of tick k − 1 leaves before its command of k − 1, which the
simulator had before it published tick k, so by the time the scene is built (its ground truth
plus :data:`~pushwatch.viz.scene.SCENE_LAG_TICKS`) what it shows is fixed by the run, not by
arrival order: identical runs, and either placement, draw the same roles.

Not so for a robot the fault plan froze: the simulator goes on without it, and when it resumes
it catches up on the ticks it missed, so its renewals of those ticks arrive after the scenes
of some of them were built, how many depending on the placement's timing. While the plan's
steps on ``faults/sim`` (stamped with their ticks, published before the truths that follow)
have a robot frozen or killed, the scene therefore reads its renewals of ticks before that
step only.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from bus_schemas.roles import SPARE

_ABSENT_FROM = ("fault_freeze", "fault_kill")  # the plan's steps that silence a robot
_ABSENT_UNTIL = ("fault_resume", "fault_restart")
RECENT_TICKS = 20  # an award or a hand-over stays in the scene this long (2 s at 10 Hz)
_KEEP = 64  # messages of each kind kept per robot: far more than the lag a scene is built at


@dataclass(frozen=True, slots=True)
class OpenAuction:
    roles: tuple[str, ...]
    announcer: str
    close_tick: int
    stations: tuple[tuple[str, m.Pose2], ...]


@dataclass(frozen=True, slots=True)
class RecentAward:
    tick: int
    announcer: str
    grants: tuple[tuple[str, str], ...]  # (role, robot); empty: no bidder
    stations: tuple[tuple[str, m.Pose2], ...]  # of the auction it closes, when known


@dataclass(frozen=True, slots=True)
class RolesAt:
    """The roles as the scene of one tick shows them."""

    acting: dict[str, str]  # robot → the role its newest renewal says (spare: none)
    taken: dict[str, int]  # robot → the tick it took its role, if within RECENT_TICKS
    silent: dict[str, int]  # robot → the tick of its newest renewal, if not of the tick before
    auctions: tuple[OpenAuction, ...]
    awards: tuple[RecentAward, ...]


class RoleBoard:
    """Fed every recorded role message of a run's robots (:meth:`feed`), it answers what the
    scene of a tick shows (:meth:`at`). Undecodable input is ignored (the view never fails)."""

    def __init__(self, keys: RunKeys, robots: tuple[str, ...]) -> None:
        self._kinds: dict[str, type[m.Message]] = {}
        for robot in robots:
            self._kinds[keys.role_renewal(robot)] = m.RoleRenewal
            self._kinds[keys.role_announce(robot)] = m.RoleAnnounce
            self._kinds[keys.role_award(robot)] = m.RoleAward
        self._faults_key = keys.faults("sim")
        self._robots = frozenset(robots)
        self._absent: dict[str, list[list[int | None]]] = {}  # robot → [start, end) ticks
        self._renewals: dict[str, deque[m.RoleRenewal]] = {r: deque(maxlen=_KEEP) for r in robots}
        self._keys = frozenset((*self._kinds, self._faults_key))
        self._announces: deque[m.RoleAnnounce] = deque(maxlen=_KEEP)
        self._awards: deque[m.RoleAward] = deque(maxlen=_KEEP)

    @property
    def keys(self) -> frozenset[str]:
        return self._keys  # built once: the scene asks for every message it is fed

    def feed(self, key: str, payload: bytes) -> None:
        if key == self._faults_key:
            self._feed_fault_step(payload)
            return
        kind = self._kinds.get(key)
        if kind is None:
            return
        try:
            msg = codec.decode(kind, payload)
        except codec.DecodeError:
            return
        if isinstance(msg, m.RoleRenewal):
            held = self._renewals.get(msg.robot)
            if held is not None:
                held.append(msg)
        elif isinstance(msg, m.RoleAnnounce):
            self._announces.append(msg)
        elif isinstance(msg, m.RoleAward):
            self._awards.append(msg)

    def _feed_fault_step(self, payload: bytes) -> None:
        """A kill/restart/freeze/resume step of the plan (``rule: op process at T s``)."""
        try:
            event = codec.decode(m.Event, payload)
        except codec.DecodeError:
            return
        words = event.detail.partition(": ")[2].split()
        robot = words[1] if len(words) > 1 else ""
        if robot not in self._robots:
            return
        windows = self._absent.setdefault(robot, [])
        if event.kind in _ABSENT_FROM and not (windows and windows[-1][1] is None):
            windows.append([event.header.tick, None])
        elif event.kind in _ABSENT_UNTIL and windows and windows[-1][1] is None:
            windows[-1][1] = event.header.tick

    def _absent_since(self, robot: str, tick: int) -> int | None:
        """The tick the plan silenced ``robot`` from, if it was silenced at ``tick``."""
        for start, end in self._absent.get(robot, ()):
            assert start is not None
            if start <= tick and (end is None or tick < end):
                return start
        return None

    def at(self, tick: int) -> RolesAt:
        """What the scene of ``tick`` shows: role messages of ticks before it (before the
        plan silenced a robot, for one it has silenced at tick − 1)."""
        acting: dict[str, str] = {}
        taken: dict[str, int] = {}
        silent: dict[str, int] = {}
        for robot, held in self._renewals.items():
            since = self._absent_since(robot, tick - 1)
            upto = tick if since is None else min(tick, since)
            before = [r for r in held if r.header.tick < upto]
            if not before:
                continue
            newest = max(before, key=lambda r: r.header.tick)
            acting[robot] = newest.role
            if newest.header.tick < tick - 1:
                silent[robot] = newest.header.tick
            if newest.role != SPARE and newest.claim_tick > 0:
                first = min(
                    (r.header.tick for r in before
                     if (r.role, r.claim_tick) == (newest.role, newest.claim_tick)),
                )  # fmt: skip
                if tick - 1 - first <= RECENT_TICKS:
                    taken[robot] = first
        return RolesAt(acting, taken, silent, self._open(tick), self._recent_awards(tick))

    def _stations(self, announcer: str, auction_tick: int) -> tuple[tuple[str, m.Pose2], ...]:
        for a in self._announces:
            if a.header.sender == announcer and a.auction_tick == auction_tick:
                return tuple((s.role, s.station) for s in a.stations)
        return ()

    def _open(self, tick: int) -> tuple[OpenAuction, ...]:
        """Auctions announced before ``tick`` and open at tick − 1 (before their close, when
        the award is made), in the order of their (tick, announcer): the first for a role is the
        one that goes on (an auction dropped for a better one simply closes unawarded)."""
        found = {
            (a.auction_tick, a.header.sender): a
            for a in self._announces
            if a.auction_tick <= tick - 1 < a.close_tick
        }
        return tuple(
            OpenAuction(
                tuple(s.role for s in a.stations),
                a.header.sender,
                a.close_tick,
                tuple((s.role, s.station) for s in a.stations),
            )
            for _, a in sorted(found.items())
        )

    def _recent_awards(self, tick: int) -> tuple[RecentAward, ...]:
        recent = sorted(
            (w for w in self._awards if 0 <= tick - 1 - w.header.tick <= RECENT_TICKS),
            key=lambda w: (w.header.tick, w.header.sender),
        )
        return tuple(
            RecentAward(
                w.header.tick,
                w.header.sender,
                tuple((g.role, g.robot) for g in w.grants),
                self._stations(w.header.sender, w.auction_tick),
            )
            for w in recent
        )


__all__ = ["OpenAuction", "RecentAward", "RoleBoard", "RolesAt"]
