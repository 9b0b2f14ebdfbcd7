"""One robot's agent process: whatever role it holds, one process, one seat in the auction.

``pushwatch agent <id> SCENARIO`` runs a :class:`Robot`. It owns what outlives a role: its bus
subscriptions (fanout.py), its outbox (every key's sequence runs on across roles), its view of
the team (Membership), its run control and its seat in the role auction (role_seat.py). The
behaviour of the role it acts in is a shell over the pure ticks:

* ``watcher``  — watcher.py: ``watcher_tick``; won by award, first ``watcher_takeover_tick``
  (to the station ahead of the formation, mapping again);
* ``pusher_1`` / ``pusher_2`` — pusher.py: ``pusher_tick`` as the left / right pusher, the
  partner the holder of the other pusher role; won by award, first ``takeover_tick`` (to the
  vacant side, docking), ``pusher_tick`` from the tick after it docked;
* none (a spare) — spare.py: wheels 0, a bid in every auction for a role it is able to hold.

The tick the seat says it acts in another role, the running shell hands that tick over
(``hand_over``): the next shell is made, takes over the subscriptions (with the recent messages
of each key) and goes on from that very tick. A holder that loses its role (another claim
stands) stands still in its shell and says so; a restarted robot listens first, in the shell of
its initial role.
"""

from __future__ import annotations

import argparse
import asyncio
from dataclasses import dataclass
from typing import Protocol

from bus_schemas.keys import RunKeys
from bus_schemas.roles import SPARE, WATCHER_ROLE, pusher_index
from bus_schemas.scenario import AgentView
from bus_schemas.team import with_capability
from pushwatch.bus import process
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.ticks import TickInputs
from pushwatch.bus.zenoh_bus import Bus
from pushwatch.nodes import pusher, spare, watcher
from pushwatch.nodes.agent_shell import (
    UNSEEN_LIMIT_S,
    Crew,
    Inbound,
    Membership,
    OneAtATime,
    RunControl,
    live,
    side_of,
)
from pushwatch.nodes.fanout import Fanout
from pushwatch.nodes.role_seat import RoleSeat, Shared


class Shell(Protocol):
    step_ready: OneAtATime

    def wire(self) -> None: ...


@dataclass
class Robot:
    bus: Bus
    keys: RunKeys
    view: AgentView
    crew: Crew
    first_tick: int | None = None
    unseen_limit_s: float = UNSEEN_LIMIT_S
    gone_at_start: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.name = name = self.crew.me.id
        # The fault layer's consume lag is the initial role's (a pusher decides from the tick
        # before): installed once per process, before anything is heard.
        self.decides_from_previous_tick = pusher_index(self.crew.me.role) is not None
        self.fan = Fanout(self.bus)
        self.out = Outbox(self.bus, name)
        self.inbound = Inbound()
        self.control = RunControl(unseen_limit_s=self.unseen_limit_s)
        self.members = Membership()
        self.members.start_gone(self.gone_at_start)
        self.step_ready = OneAtATime(self._step_ready)
        self.seat = RoleSeat(
            self.bus, self.keys, TickInputs(self.bus), self.out, self.inbound, self.view,
            self.crew, self.members, on_heard=self.step_ready,
        )  # fmt: skip
        self.shared = Shared(
            self.out, self.inbound, self.control, self.members, self.seat, self.hand_over
        )
        self.role = self.crew.me.role
        self.shell: Shell = self._shell(self.role, self.first_tick, taking_over=False)
        self.hand_overs: list[tuple[int, str]] = []

    def _step_ready(self) -> None:
        self.shell.step_ready()

    def _shell(self, role: str, first_tick: int | None, *, taking_over: bool) -> Shell:
        args = (self.fan, self.keys, self.view, self.crew)
        common = {
            "first_tick": first_tick,
            "unseen_limit_s": self.unseen_limit_s,
            "gone_at_start": self.gone_at_start,
            "shared": self.shared,
        }
        if role == WATCHER_ROLE:
            return watcher.Watcher(*args, **common, taking_over=taking_over)  # type: ignore[arg-type]
        if pusher_index(role) is not None:
            side = side_of(role, self.view.roles.pushers)
            slot = pusher_index(role) or 0
            return pusher.Pusher(*args, side, **common, taking_over=taking_over, slot=slot)  # type: ignore[arg-type]
        return spare.Spare(*args, **common)  # type: ignore[arg-type]

    def wire(self) -> None:
        """Every key a shell of this robot may read, subscribed now; the first shell wired; then
        the seat, the run control and, last, its token."""
        k, me = self.keys, self.crew.me
        keys = [k.pose(me.id), k.clock]
        if "watch" in me.capabilities:
            keys += [k.lidar(me.id), k.target(me.id)]
        if "push" in me.capabilities:
            keys.append(k.box_sensing(me.id))
        keys += [k.state(robot) for robot in self.crew.robots if robot != me.id]
        keys += [k.perception_of(r) for r in with_capability(self.crew.team, "watch")]
        for key in keys:
            self.fan.declare(key)
        self._wire_shell(self.shell)
        self.seat.wire()
        self.control.wire(self.bus, k, self.inbound, self.name)
        self.bus.declare_alive(k.alive(self.name))

    def _wire_shell(self, shell: Shell) -> None:
        self.fan.owner = shell
        shell.wire()
        self.fan.replay()

    def hand_over(self, role: str | None, tick: int) -> None:
        """From ``tick`` on this robot acts in ``role`` (None: none): its shell for it."""
        role = SPARE if role is None else role
        taking_over = self.seat.claim_tick > 0
        self.hand_overs.append((tick, role))
        stamp = tick * (1_000_000_000 // self.view.sim.control_hz)
        what = "taking it over" if taking_over and role != SPARE else "as it stands"
        self.out.event(self.keys.events(self.name), tick, stamp, "role_shell", f"{role}: {what}")
        self.role = role
        self.shell = self._shell(role, tick, taking_over=taking_over)
        self._wire_shell(self.shell)
        self.shell.step_ready()


async def serve(
    args: argparse.Namespace, view: AgentView, crew: Crew, opener: process.BusOpener, team: str
) -> None:
    loop = asyncio.get_running_loop()
    with opener(args, loop) as bus:
        robot = Robot(
            bus, RunKeys(args.run_id, team), view, crew, first_tick=args.first_tick,
            unseen_limit_s=args.unseen_limit_s, gone_at_start=tuple(args.gone),
        )  # fmt: skip
        await live(robot, bus, args, crew.me.id)


def body(
    args: argparse.Namespace,
    view: AgentView,
    crew: Crew,
    opener: process.BusOpener,
    team: str = "",
) -> process.Body:
    """The robot's life for these arguments (pushwatch/nodes/agent.py), on the keys of its
    team (``team``: its name in a scenario of several; "" the one team's, the run's keys)."""
    return lambda: serve(args, view, crew, opener, team)


__all__ = ["Robot", "body"]
