"""The simulator's ear for a team that has stopped for good (issues 14 and 12).

With the watcher lost and no spare left, the pushers go on with the last map while that is safe
and then stop (agents/strategy/degraded.py); a stop that holds is announced by each pusher as a
``stopped_for_good`` event, and going on again as ``degraded_go``. The simulator hears those on
``events/<robot>`` and keeps each robot's newest; whether the team has stopped for good is
``degraded.team_stopped_for_good``'s to say, and the simulator ends the run on it once the
watcher role is also unfilled for good (sim_roles.py).

A formation the progress watchdog stalled (formation.py: STALLED, never undone) is announced
as ``stalled_for_good`` once it has stood ``FINAL_STOP_S``; the simulator ends the run once
every pusher role's holder said so, whatever the watcher does (no perception moves a stall).

Deterministic in lockstep: a pusher publishes the events of tick t before its command of tick t
(pushwatch/nodes/pusher.py), so once the simulator holds every command of tick t it holds those
events too; they are applied by tick, whatever order they came in.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from agents.strategy.degraded import StopSaid
from agents.strategy.pusher_tick import (
    DEGRADED_GO_EVENT,
    STALLED_FOR_GOOD_EVENT,
    STOPPED_FOR_GOOD_EVENT,
)
from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys


@dataclass
class StopBook:
    """Each robot's newest degraded announcement (stopped for good, or going on) by tick."""

    heard: list[tuple[str, StopSaid]] = field(default_factory=list)
    said: dict[str, StopSaid] = field(default_factory=dict)
    rejected: int = 0

    def wire(self, subscribe: Callable[[str, Callable[[str, bytes], None]], None], keys: RunKeys,
             robots: Iterable[str]) -> None:  # fmt: skip
        for robot in robots:
            subscribe(keys.events(robot), self._on_event)

    def _on_event(self, _key: str, payload: bytes) -> None:
        try:
            event = codec.decode(m.Event, payload)
        except codec.DecodeError:
            self.rejected += 1
            return
        if event.kind not in (STOPPED_FOR_GOOD_EVENT, STALLED_FOR_GOOD_EVENT, DEGRADED_GO_EVENT):
            return
        stalled = event.kind == STALLED_FOR_GOOD_EVENT
        final = stalled or event.kind == STOPPED_FOR_GOOD_EVENT
        said = StopSaid(event.header.tick, final, event.detail, stalled)
        self.heard.append((event.source, said))

    def said_up_to(self, tick: int) -> dict[str, StopSaid]:
        """Each robot's newest announcement of a tick up to ``tick``."""
        later = []
        for robot, stop in self.heard:
            if stop.tick > tick:
                later.append((robot, stop))
                continue
            last = self.said.get(robot)
            if last is None or stop.tick > last.tick:
                self.said[robot] = stop
        self.heard = later
        return self.said
