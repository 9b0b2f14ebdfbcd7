"""A pure lockstep bus for several role cores: the test double the property tests drive.

Each tick every robot that is up runs ``role_tick`` on what was delivered to it for that tick,
and each draft it says goes through the real contract — encoded and decoded by the codec on
the key it would travel on — to every other robot, as ``Faults.link`` decides: delivered for
the next tick, ``d`` ticks later, or lost. ``Faults.down`` says which robots are crashed at a
tick: a crashed robot hears and says nothing, and when it is up again it starts from a fresh
memory joining at that tick (a restart). Deterministic: no clock, no randomness; the faults
are functions of (tick, sender, receiver), e.g. drawn beforehand from a seeded schedule.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from agents.roles.auction import RoleConfig, RoleInputs, RoleMemory, initial_memory, role_tick
from agents.roles.drafts import Draft
from agents.roles.wire import from_message, key_of, to_message
from bus_schemas import codec
from bus_schemas.header import Sequencer
from bus_schemas.keys import RunKeys
from bus_schemas.messages import Pose2

# (tick said, sender, receiver) → extra ticks of delay (0: heard the next tick), None: lost.
Link = Callable[[int, str, str], int | None]
Down = Callable[[int, str], bool]


@dataclass(frozen=True)
class Faults:
    link: Link = lambda tick, sender, receiver: 0
    down: Down = lambda tick, robot: False


@dataclass(frozen=True)
class TickRecord:
    tick: int
    acting: Mapping[str, str | None]  # robot (up) → the role it acts in
    events: tuple[tuple[str, str, str, str], ...]  # (robot, kind, role, detail)


class LockstepNetwork:
    def __init__(
        self,
        configs: Mapping[str, RoleConfig],
        stations: Mapping[str, Pose2],
        holders: Mapping[str, str],
        poses: Mapping[str, Pose2],
        faults: Faults = Faults(),
        *,
        reverse_delivery: bool = False,  # hand each inbox over in reverse: order must not matter
    ) -> None:
        self.configs, self.stations, self.holders, self.poses = configs, stations, holders, poses
        self.faults, self.reverse = faults, reverse_delivery
        self.keys = RunKeys("roles")
        self.memory: dict[str, RoleMemory] = {}
        self.sequencers = {robot: Sequencer(robot) for robot in configs}
        self.inbox: dict[int, dict[str, list[Draft]]] = defaultdict(lambda: defaultdict(list))
        self.history: list[TickRecord] = []

    def run(self, ticks: int) -> list[TickRecord]:
        for tick in range(len(self.history), ticks):
            self.history.append(self.step(tick))
        return self.history

    def step(self, tick: int) -> TickRecord:
        acting: dict[str, str | None] = {}
        events: list[tuple[str, str, str, str]] = []
        said: list[Draft] = []
        for robot in sorted(self.configs):
            if self.faults.down(tick, robot):
                self.memory.pop(robot, None)
                continue
            memory = self.memory.get(robot) or self._fresh(robot, tick)
            heard = self.inbox[tick].pop(robot, [])
            if self.reverse:
                heard.reverse()
            out = role_tick(
                self.configs[robot], RoleInputs(tick, self.poses[robot], tuple(heard)), memory
            )
            self.memory[robot] = out.memory
            acting[robot] = out.acting
            events += [(robot, e.kind, e.role, e.detail) for e in out.events]
            said += out.said
        self.inbox.pop(tick, None)
        for draft in said:
            self._send(tick, draft)
        return TickRecord(tick, acting, tuple(events))

    def _fresh(self, robot: str, tick: int) -> RoleMemory:
        config = self.configs[robot]
        return initial_memory(config, self.stations, self.holders, self.poses[robot], tick)

    def _send(self, tick: int, draft: Draft) -> None:
        """Through the wire: the payload every receiver decodes is the one a shell would send."""
        message = to_message(draft, self.sequencers[draft.sender].header(tick, 0))
        kind = codec.type_for_key(key_of(draft, self.keys))
        if kind is not type(message):
            raise TypeError(f"{key_of(draft, self.keys)} carries {kind}, not {type(message)}")
        payload = codec.encode(message)
        for receiver in sorted(self.configs):
            if receiver == draft.sender:
                continue
            delay = self.faults.link(tick, draft.sender, receiver)
            if delay is not None:
                decoded = codec.decode(kind, payload)
                self.inbox[tick + 1 + delay][receiver].append(from_message(decoded))
