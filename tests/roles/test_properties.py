"""Several robots' role cores through a seeded schedule of loss, delay, partitions and crashes
(agents/roles/network.py): after the last fault every role has exactly one holder within a
bound, no role has two holders on two ticks in a row after the healing, and the same schedule
gives the same run whatever order each inbox is handed over in."""

from __future__ import annotations

import random
from dataclasses import dataclass

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agents.roles.auction import BID_WINDOW_TICKS, LISTEN_TICKS, RETRY_TICKS
from agents.roles.network import Faults
from tests.roles.team import GRACE, POSES, ROLES, holders_at, network

ROBOTS = tuple(POSES)
FAULT_END = 60  # every fault is over by this tick
# A holder silent from the last fault on: vacant after the grace, announced at the latest a
# retry later, awarded a bid window after, taken the tick after; a grant declined (its winner
# won two roles at once) waits a grace and a retry more.
BOUND = 2 * (GRACE + RETRY_TICKS + BID_WINDOW_TICKS + 1) + LISTEN_TICKS + 1


@dataclass(frozen=True)
class Schedule:
    seed: int
    loss: float
    max_delay: int
    partitions: tuple[tuple[int, int, frozenset[str]], ...]  # [start, end): cut off from the rest
    crashes: tuple[tuple[str, int, int | None], ...]  # robot, down from, up again (None: never)

    def faults(self) -> Faults:
        # Every draw made now, from the seed: the run is a function of the schedule alone.
        rng = random.Random(self.seed)
        fate = {
            (tick, s, r): (None if rng.random() < self.loss else rng.randint(0, self.max_delay))
            for tick in range(FAULT_END)
            for s in ROBOTS
            for r in ROBOTS
        }

        def link(tick: int, sender: str, receiver: str) -> int | None:
            for start, end, group in self.partitions:
                if start <= tick < end and (sender in group) != (receiver in group):
                    return None
            if tick >= FAULT_END:
                return 0
            delay = fate[(tick, sender, receiver)]
            return None if delay is None else min(delay, FAULT_END - tick)

        def down(tick: int, robot: str) -> bool:
            return any(
                r == robot and start <= tick and (up is None or tick < up)
                for r, start, up in self.crashes
            )

        return Faults(link=link, down=down)


def windows() -> st.SearchStrategy[tuple[int, int]]:
    return st.tuples(st.integers(0, FAULT_END - 1), st.integers(1, 30)).map(
        lambda w: (w[0], min(FAULT_END, w[0] + w[1]))
    )


@st.composite
def schedules(draw: st.DrawFn) -> Schedule:
    partitions = tuple(
        (start, end, frozenset(draw(st.sets(st.sampled_from(ROBOTS), min_size=1, max_size=2))))
        for start, end in draw(st.lists(windows(), max_size=2))
    )
    # At most two robots lost for good: three roles need three robots left.
    crashed = draw(st.lists(st.sampled_from(ROBOTS), unique=True, max_size=3))
    crashes = []
    for i, robot in enumerate(crashed):
        start, end = draw(windows())
        crashes.append((robot, start, end if i >= 2 or draw(st.booleans()) else None))
    return Schedule(
        seed=draw(st.integers(0, 2**32 - 1)),
        loss=draw(st.sampled_from([0.0, 0.1, 0.3])),
        max_delay=draw(st.integers(0, 3)),
        partitions=partitions,
        crashes=tuple(crashes),
    )


def run(schedule: Schedule, reverse: bool = False) -> list[dict[str, list[str]]]:
    net = network(schedule.faults(), reverse=reverse)
    net.run(FAULT_END + BOUND + 20)
    return [holders_at(net, tick) for tick in range(len(net.history))]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(schedule=schedules())
def test_one_holder_per_role_after_the_faults_and_never_two_for_long(schedule: Schedule) -> None:
    ticks = run(schedule)
    for tick in range(FAULT_END + BOUND, len(ticks)):
        assert all(len(ticks[tick][role]) == 1 for role in ROLES), (tick, ticks[tick])
    for tick in range(FAULT_END + 1, len(ticks) - 1):
        for role in ROLES:
            twice = len(ticks[tick][role]) > 1 and len(ticks[tick + 1][role]) > 1
            assert not twice, (role, tick, ticks[tick][role], ticks[tick + 1][role])
    assert run(schedule, reverse=True) == ticks
