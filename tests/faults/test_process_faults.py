"""Process faults, piece by piece: the agents' membership, the launcher's executor and team."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys, sender_of
from pushwatch.bus.ticks import TickBuffer
from pushwatch.faults.schedule import process_faults, process_steps
from pushwatch.launch.launcher import Team
from pushwatch.launch.process_faults import ProcessFaultExecutor
from pushwatch.nodes.agent_shell import Membership
from pushwatch.nodes.process_faults import DONE_KIND
from tests.faults.helpers import plan

KEYS = RunKeys("r1")
CRASH = '[[rule]]\nname = "crash"\nkill = { process = "pusher_l", at_s = 10, restart_after_s = 2 }'


def alive(name: str) -> str:
    return KEYS.alive(name)


def test_membership_knows_lost_and_returned_peers() -> None:
    team = Membership()
    assert team.on_alive(alive("pusher_l"), False) is None  # never seen: not gone
    assert team.on_alive(alive("pusher_l"), True) is None
    assert team.heard("pusher_l", 0) is None and team.heard("pusher_l", 1) is None
    assert team.on_alive(alive("pusher_l"), False) == "peer_lost"
    assert team.gone == {"pusher_l"} and team.returns == {}
    assert team.on_alive(alive("pusher_l"), True) == "peer_back"
    assert team.gone == set() and team.awaits_word_from("pusher_l")
    # Its next message says how it came back: numbered from 0 again, it restarted.
    assert team.heard("pusher_l", 0) == "peer_restarted"
    assert team.returns == {"pusher_l": 1} and not team.awaits_word_from("pusher_l")
    assert team.heard("pusher_l", 1) is None


def test_a_peer_back_from_a_cut_link_is_not_a_restart() -> None:
    """Its numbers go on (the same number again: what it sends again after the cut)."""
    team = Membership()
    team.on_alive(alive("watcher"), True)
    team.heard("watcher", 41)
    team.on_alive(alive("watcher"), False)
    assert team.on_alive(alive("watcher"), True) == "peer_back"
    assert team.heard("watcher", 41) == "peer_reconnected"
    assert team.returns == {} and team.reconnects == {"watcher": 1}
    # Lost again, and this time it spoke before its token was back: still told apart.
    team.on_alive(alive("watcher"), False)
    assert team.heard("watcher", 57) == "peer_reconnected"
    assert team.on_alive(alive("watcher"), True) == "peer_back"
    assert not team.awaits_word_from("watcher")
    # A peer lost before it said anything has no history to keep: taken for a restart.
    team.on_alive(alive("pusher_r"), True)
    team.on_alive(alive("pusher_r"), False)
    assert team.heard("pusher_r", 5) == "peer_restarted"


def test_a_peer_down_as_an_agent_starts_is_gone_and_its_return_is_news() -> None:
    """A restarted agent told that its partner is down too (--gone) does not wait for it,
    reports its return (the simulator waits for that word) and takes it for a new life."""
    agent = Membership()
    agent.start_gone(["pusher_r"])
    assert agent.gone == {"pusher_r"} and agent.awaits_word_from("pusher_r")
    assert agent.on_alive(alive("watcher"), True) is None  # in sight: not news
    assert agent.on_alive(alive("pusher_r"), True) == "peer_back"
    assert agent.gone == set()
    assert agent.heard("pusher_r", 0) == "peer_restarted"
    assert agent.returns == {"pusher_r": 1}
    # Without --gone the same token is only a peer coming into sight: no word of it.
    fresh = Membership()
    assert fresh.on_alive(alive("pusher_r"), True) is None


def test_membership_knows_at_which_ticks_a_peer_was_gone() -> None:
    """Killed while this agent was at tick 75, back while it was at 77: gone at 75 and 76 (it
    sent nothing for them), not at 74 nor at 77."""
    agent = Membership()
    agent.on_alive(alive("watcher"), True, 0)
    agent.on_alive(alive("watcher"), False, 75)
    assert agent.was_gone_at("watcher", 80)  # gone now
    agent.on_alive(alive("watcher"), True, 77)
    assert [t for t in range(72, 80) if agent.was_gone_at("watcher", t)] == [75, 76]
    assert not agent.was_gone_at("pusher_l", 75)  # never lost
    # Down as the agent started (--gone): gone at every tick before its return.
    late = Membership()
    late.start_gone(["watcher"])
    late.on_alive(alive("watcher"), True, 130)
    assert late.was_gone_at("watcher", 129) and not late.was_gone_at("watcher", 130)


def test_a_late_message_from_before_a_loss_does_not_say_how_the_peer_came_back() -> None:
    """Delayed, the states of a killed pusher's old life arrive after its loss: their numbers
    go on, but they were sent before it — its new life's first message tells."""
    agent = Membership()
    agent.on_alive(alive("pusher_l"), True, 0)
    agent.heard("pusher_l", 97, 97)
    agent.on_alive(alive("pusher_l"), False, 100)
    assert agent.heard("pusher_l", 98, 98) is None  # of tick 98, held 2 ticks
    assert agent.heard("pusher_l", 99, 99) is None
    assert agent.on_alive(alive("pusher_l"), True, 120) == "peer_back"
    assert agent.heard("pusher_l", 0, 120) == "peer_restarted"
    assert agent.returns == {"pusher_l": 1} and agent.reconnects == {}


def test_an_agent_that_lost_the_simulator_joins_the_newest_tick_once_back() -> None:
    """In lockstep the simulator waits for it (the newest tick is its next): no jump. If it went
    on without it (a deadline tripped), the ticks missed are not coming: it joins the newest."""
    agent = Membership()
    agent.on_alive(alive("sim"), True)
    agent.handled(0)
    assert agent.next_tick(40, newest_clock_tick=45) == 40  # not lost: no jump
    agent.on_alive(alive("sim"), False)
    assert agent.rejoin
    agent.on_alive(alive("sim"), True)
    assert agent.next_tick(40, newest_clock_tick=40) == 40
    assert agent.next_tick(40, newest_clock_tick=140) == 140
    agent.handled(140)
    assert not agent.rejoin and not agent.rejoining(140)  # not a restart: its history stands
    assert agent.next_tick(141, newest_clock_tick=150) == 141


def test_a_late_or_restarted_agent_joins_at_the_newest_tick() -> None:
    late = Membership()
    assert late.next_tick(0, newest_clock_tick=-1) == 0  # nothing seen yet
    assert late.next_tick(0, newest_clock_tick=57) == 57
    late.handled(57)
    assert late.rejoining(57) and not late.rejoining(58)
    assert late.next_tick(58, newest_clock_tick=90) == 58  # joined: no more jumps
    # Told its first tick (--first-tick 120): no earlier one, and a later one if the run is
    # there already (restarted after a kill from outside, it was not waited for).
    told = Membership()
    assert told.next_tick(120, newest_clock_tick=119) == 120
    assert told.next_tick(120, newest_clock_tick=126) == 126
    first = Membership()
    first.handled(0)
    assert not first.rejoining(0)  # tick 0 is everyone's start, not a rejoin


def test_a_cleared_tick_buffer_is_as_new() -> None:
    buf: TickBuffer[str] = TickBuffer()
    for t in range(5):
        buf.put(t, f"m{t}")
    buf.clear()
    assert buf.latest_tick == -1 and buf.latest() is None and not buf.has(3)
    assert buf.latest_at_or_before(10) is None
    buf.put(7, "new")
    assert buf.latest_at_or_before(10) == (7, "new")


def test_sender_of_a_key() -> None:
    assert sender_of("sim/pusher_l/pose") == "sim"
    assert sender_of("truth/state") == "sim"
    assert sender_of("agent/watcher/perception") == "watcher"
    assert sender_of("events/launcher") == "launcher"
    assert sender_of("alive/sim") is None


class FakeTeam:
    """The launcher's team as the executor sees it: what was done, in order."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, str, int | None]] = []

    def kill(self, name: str) -> None:
        self.calls.append(("kill", name, None))

    def restart(self, name: str, first_tick: int) -> None:
        self.calls.append(("restart", name, first_tick))

    def freeze(self, name: str) -> None:
        self.calls.append(("freeze", name, None))

    def resume(self, name: str) -> None:
        self.calls.append(("resume", name, None))


class FakeBus:
    def __init__(self) -> None:
        self.puts: list[tuple[str, bytes]] = []

    def subscribe(self, key: str, handler: object) -> None:
        pass

    def put(self, key: str, payload: bytes) -> None:
        self.puts.append((key, payload))


def request(kind: str, detail: str, tick: int) -> bytes:
    header = m.Header(sender="sim", seq=0, tick=tick, stamp_ns=tick * 100_000_000)
    return codec.encode(m.Event(header=header, kind=kind, source="sim", detail=detail))


def test_the_executor_does_each_planned_step_once_and_acknowledges_it() -> None:
    team, bus = FakeTeam(), FakeBus()
    executor = ProcessFaultExecutor(plan(CRASH), team, KEYS)
    executor.wire(bus)  # type: ignore[arg-type]
    kill, restart = process_steps(process_faults(plan(CRASH)))
    executor.on_request("k", request(kill.event_kind, kill.detail, 100))
    executor.on_request("k", request(kill.event_kind, kill.detail, 100))  # repeated: once
    executor.on_request("k", request(restart.event_kind, restart.detail, 120))
    assert team.calls == [("kill", "pusher_l", None), ("restart", "pusher_l", 120)]
    acks = [codec.decode(m.Event, p) for k, p in bus.puts if k == KEYS.events("launcher")]
    assert [(a.kind, a.detail, a.header.tick) for a in acks] == [
        (DONE_KIND, kill.detail, 100),
        (DONE_KIND, kill.detail, 100),
        (DONE_KIND, restart.detail, 120),
    ]


def test_the_executor_ignores_what_the_plan_does_not_say() -> None:
    team, bus = FakeTeam(), FakeBus()
    executor = ProcessFaultExecutor(plan(CRASH), team, KEYS)
    executor.wire(bus)  # type: ignore[arg-type]
    (kill, _) = process_steps(process_faults(plan(CRASH)))
    executor.on_request("k", request("fault_kill", "crash: kill watcher at 10 s", 100))
    executor.on_request("k", request("fault_freeze", kill.detail, 100))  # wrong kind
    executor.on_request("k", b"junk")
    assert team.calls == [] and bus.puts == []


def _state(pid: int) -> str:
    stat = Path(f"/proc/{pid}/stat").read_text()
    return stat.rsplit(")", 1)[1].split()[0]


def test_the_team_kills_restarts_freezes_and_resumes_real_processes() -> None:
    # A sleeper stands in for `python -m pushwatch ...` (the arguments are ignored by it).
    team = Team(program=[sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        team.start("x", ["agent", "pusher_l"])
        team.start("y", ["agent", "spare_1"])
        first = team.child("x")
        assert first is not None
        team.freeze("x")
        assert _state(first.popen.pid) in ("T", "t")  # stopped before freeze() returns
        team.resume("x")
        deadline = time.monotonic() + 5
        while _state(first.popen.pid) in ("T", "t") and time.monotonic() < deadline:
            time.sleep(0.01)
        assert _state(first.popen.pid) not in ("T", "t")
        team.freeze("x")
        team.kill("x")  # a frozen child dies too
        assert team.child("x") is None and first.popen.returncode == -9
        team.kill("y")
        assert team.exited() == []  # a planned death is not the run's failure
        team.restart("x", first_tick=120)
        second = team.child("x")
        assert second is not None and second.popen.pid != first.popen.pid
        args = list(second.popen.args)  # type: ignore[arg-type]
        at = args.index("--first-tick")
        assert args[at : at + 2] == ["--first-tick", "120"]
        # The other agent the team started (any robot id) is down too: said so as it starts.
        gone = [args[i + 1] for i, a in enumerate(args) if a == "--gone"]
        assert gone == ["y"]
        team.freeze("x")
    finally:
        team.stop(grace_s=0.0)  # resumes the frozen one so that SIGTERM reaches it
    assert all(c.poll() is not None for c in team.children)
    assert set(team.cpu_s()) == {"x", "y"} and all(v is not None for v in team.cpu_s().values())
