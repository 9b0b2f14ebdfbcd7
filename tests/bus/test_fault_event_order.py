"""The runtime's fault events leave in an order of their own, not in arrival order.

Messages of one tick from several senders arrive in an order that depends on timing; each fault
event takes the next ``seq`` of ``faults/<receiver>``. In lockstep the events wait until their
tick is settled and leave sorted by the message they are about, so the same run records the
same payloads (tests/integration/test_placements.py relies on it).
"""

from __future__ import annotations

import asyncio

from bus_schemas import codec
from bus_schemas import messages as m
from pushwatch.bus.faulting import SETTLED_LAG_TICKS, FaultFilter
from pushwatch.faults import FaultEngine, FaultInbox
from pushwatch.faults.inbox import Clock
from tests.faults.helpers import plan

PREFIX = "pushwatch/r1/"
DROP_ALL = '[[rule]]\nname = "cut"\nkeys = ["agent/*/cmd"]\ndrop = { probability = 1.0 }'
AGENTS = ("watcher", "pusher_l", "pusher_r")
LOOP = asyncio.get_event_loop_policy().new_event_loop()


def fault_filter(clock: Clock = "lockstep") -> tuple[FaultFilter, list[tuple[int, str]]]:
    engine = FaultEngine(plan(DROP_ALL), 0, "sim")
    inbox: FaultInbox[tuple[object, bytes]] = FaultInbox(engine, prefix=PREFIX, clock=clock)
    emitted: list[tuple[int, str]] = []

    def emit(_kind: str, tick: int, _stamp: int, detail: str) -> None:
        emitted.append((tick, detail.split(": ")[1]))

    # The loop only schedules realtime holds, which these plans have none of.
    return FaultFilter(inbox, emit, LOOP, PREFIX), emitted  # type: ignore[arg-type]


def command(robot: str, tick: int) -> bytes:
    header = m.Header(sender=robot, seq=tick, tick=tick, stamp_ns=tick * 100_000_000)
    return codec.encode(
        m.WheelCommand(header=header, robot=robot, phi_l_radps=0.0, phi_r_radps=0.0)
    )


def arrive(faults: FaultFilter, robots: tuple[str, ...], tick: int) -> None:
    for robot in robots:
        faults.deliver(lambda _k, _p: None, f"{PREFIX}agent/{robot}/cmd", command(robot, tick))


def run_ticks(order_of_tick: dict[int, tuple[str, ...]]) -> list[tuple[int, str]]:
    faults, emitted = fault_filter()
    for tick, robots in order_of_tick.items():
        faults.advance(tick)
        arrive(faults, robots, tick)
    faults.flush()
    return emitted


def test_the_same_messages_in_any_arrival_order_give_the_same_events() -> None:
    one = run_ticks({t: AGENTS for t in range(6)})
    other = run_ticks({t: tuple(reversed(AGENTS)) if t % 2 else AGENTS for t in range(6)})
    assert one == other
    assert len(one) == 6 * 3
    assert one == sorted(one)  # by tick, then key


def test_events_leave_once_their_tick_is_settled_not_before() -> None:
    faults, emitted = fault_filter()
    faults.advance(3)
    arrive(faults, AGENTS, 3)
    faults.advance(3 + SETTLED_LAG_TICKS - 1)
    assert emitted == []
    faults.advance(3 + SETTLED_LAG_TICKS)
    assert [tick for tick, _ in emitted] == [3, 3, 3]


def test_a_late_message_waits_for_the_end_and_a_catching_up_receiver_publishes_nothing() -> None:
    faults, emitted = fault_filter()
    faults.advance(10)  # ticks up to 8 are published
    arrive(faults, ("pusher_r",), 5)  # a frozen sender's backlog: its tick is long published
    faults.advance(12, catching_up=True)
    arrive(faults, ("watcher",), 9)
    faults.advance(13, catching_up=True)
    assert emitted == []
    faults.advance(14)
    assert emitted == [(9, "agent/watcher/cmd from watcher seq 9")]
    faults.flush()
    assert emitted[-1] == (5, "agent/pusher_r/cmd from pusher_r seq 5")


FREEZE_AND_CUT = """
[[rule]]
name = "hang"
freeze = { process = "pusher_r", at_s = 1.0, for_s = 0.5 }

[[rule]]
name = "cut"
keys = ["agent/pusher_l/cmd"]
drop = { probability = 1.0 }
"""
FROZEN_TICKS = range(10, 15)  # stamped in [1.0 s, 1.5 s) at 10 Hz


def frozen_run(backlog_arrives: dict[int, range]) -> list[tuple[int, str]]:
    """Ticks 0..24 at the simulator, pusher_l's commands all dropped (events of every tick);
    pusher_r's commands of its frozen ticks arrive where ``backlog_arrives`` puts them (after
    the simulator began that tick), the others in their tick."""
    engine = FaultEngine(plan(FREEZE_AND_CUT), 0, "sim")
    inbox: FaultInbox[tuple[object, bytes]] = FaultInbox(engine, prefix=PREFIX)
    emitted: list[tuple[int, str]] = []

    def emit(_kind: str, tick: int, _stamp: int, detail: str) -> None:
        emitted.append((tick, detail.split(": ")[1]))

    faults = FaultFilter(inbox, emit, LOOP, PREFIX)  # type: ignore[arg-type]
    for tick in range(25):
        faults.advance(tick)
        arrive(faults, ("pusher_l",), tick)
        if tick not in FROZEN_TICKS:
            arrive(faults, ("pusher_r",), tick)
        for sent in backlog_arrives.get(tick, range(0)):
            arrive(faults, ("pusher_r",), sent)
    faults.flush()
    return emitted


def test_a_frozen_senders_messages_give_the_same_events_whenever_they_arrive() -> None:
    """A frozen process sends the messages stamped in its freeze when it happens to run: ahead
    of the freeze (it settled those ticks as silent before the signal came), part before and
    part after, or all after it resumed. Their events must not depend on which."""
    ahead = frozen_run({10: FROZEN_TICKS})
    split = frozen_run({11: range(10, 13), 15: range(13, 15)})  # stopped in the middle
    after = frozen_run({15: FROZEN_TICKS})
    much_later = frozen_run({20: FROZEN_TICKS})
    assert ahead == split == after == much_later
    frozen = [e for e in ahead if "pusher_r" in e[1]]
    assert [tick for tick, _ in frozen] == list(FROZEN_TICKS)
    assert len(ahead) == 25 + len(FROZEN_TICKS)


def frozen_receiver_run(ran_ahead: bool) -> list[tuple[int, str]]:
    """pusher_r is the frozen one: what the others sent in its freeze reaches it after it
    resumes, while it either had run through its frozen ticks ahead of the signal (silent:
    settled) or works them off after it, catching up."""
    engine = FaultEngine(plan(FREEZE_AND_CUT), 0, "pusher_r")
    inbox: FaultInbox[tuple[object, bytes]] = FaultInbox(engine, prefix=PREFIX)
    emitted: list[tuple[int, str]] = []

    def emit(_kind: str, tick: int, _stamp: int, detail: str) -> None:
        emitted.append((tick, detail.split(": ")[1]))

    faults = FaultFilter(inbox, emit, LOOP, PREFIX)  # type: ignore[arg-type]
    for tick in range(10):
        faults.advance(tick, clock_tick=tick)
        arrive(faults, ("watcher",), tick)
    for tick in FROZEN_TICKS:
        if ran_ahead:
            faults.advance(tick, clock_tick=9)
    for sent in FROZEN_TICKS:  # the socket's backlog, handed on after the resume
        arrive(faults, ("watcher",), sent)
        if not ran_ahead:
            faults.advance(sent, catching_up=True, clock_tick=15)
    for tick in range(15, 25):
        faults.advance(tick, clock_tick=tick)
        arrive(faults, ("watcher",), tick)
    faults.flush()
    return emitted


def test_what_a_frozen_receiver_lost_gives_the_same_events_however_it_caught_up() -> None:
    ahead, behind = frozen_receiver_run(ran_ahead=True), frozen_receiver_run(ran_ahead=False)
    assert ahead == behind
    assert [tick for tick, _ in ahead] == list(FROZEN_TICKS)


def teardown_module() -> None:
    LOOP.close()


def test_in_realtime_events_leave_at_once() -> None:
    faults, emitted = fault_filter("realtime")
    arrive(faults, AGENTS, 0)
    assert len(emitted) == 3
