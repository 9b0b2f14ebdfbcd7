"""Access control: the secured profile (deploy/router-secured.json5) against rogue sessions.

The router runs the shipped secured config (installed with fresh passwords) on a free loopback
port, multicast scouting off. A rogue is either someone without valid credentials, who cannot
even connect, or a *valid* identity publishing keys it does not own: another robot's wheel
commands or role claims (``agent/<robot>/role/*``: the auction), the simulator's world
(``sim/**``) or ground truth (``truth/**``). The same procedure
against the plain router delivers every forged message, so the secured result is no accident of
timing: there, legitimate subscribers never receive a single one.
"""

from __future__ import annotations

import asyncio
import random
import threading
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import PUSHERS, ROBOTS, SIMULATOR, WATCHER, RunKeys, partner_of, topic_of
from pushwatch.bus.security import PROCESSES, Profile
from pushwatch.bus.zenoh_bus import BusConfig, BusError, open_bus, open_router
from pushwatch.recording import iter_messages
from tests.conftest import free_port
from tests.deploy.acl_helpers import WAIT_S, Inbox, message, publish_until_seen, until
from tests.deploy.procs import (
    DEPLOY,
    TEAM,
    Processes,
    assert_delivered,
    recorded_summary,
    start_team,
)

SETTLE_S = 0.3  # after the last control message arrived, in case anything else is in flight


@dataclass
class Router:
    endpoint: str
    profile: Profile | None  # None: the plain router, no credentials

    def config(self, identity: str) -> BusConfig:
        if self.profile is None:
            return BusConfig(connect=(self.endpoint,))
        path = self.profile.client_config(identity)
        return BusConfig(connect=(self.endpoint,), config_file=str(path))


@pytest.fixture
def secured_router(secured: Profile) -> Iterator[Router]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open_router([endpoint], config_file=str(secured.router_config)):
        yield Router(endpoint, secured)


@pytest.fixture
def plain_router() -> Iterator[Router]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open_router([endpoint], config_file=str(DEPLOY / "router.json5")):
        yield Router(endpoint, None)


@pytest.fixture(params=["secured", "plain"])
def any_router(request: pytest.FixtureRequest) -> Router:
    router: Router = request.getfixturevalue(f"{request.param}_router")
    return router


# ---- who owns what


def catalogue(keys: RunKeys) -> dict[str, type[m.Message]]:
    """Every key of a run that anyone publishes, with its message type."""
    found: dict[str, type[m.Message]] = {
        keys.clock: m.ClockTick,
        keys.truth: m.GroundTruth,
        keys.world: m.WorldDescription,
        keys.summary: m.RunSummary,
        keys.perception: m.Perception,
        keys.lidar(WATCHER): m.LidarScan,
        keys.target(WATCHER): m.TargetSighting,
    }
    for robot in ROBOTS:
        found[keys.pose(robot)] = m.RobotPose
        found[keys.command(robot)] = m.WheelCommand
        found[keys.state(robot)] = m.AgentState
        found[keys.role_announce(robot)] = m.RoleAnnounce
        found[keys.role_bid(robot)] = m.RoleBid
        found[keys.role_award(robot)] = m.RoleAward
        found[keys.role_renewal(robot)] = m.RoleRenewal
    for pusher in PUSHERS:
        found[keys.box_sensing(pusher)] = m.BoxSensing
    for process in PROCESSES:
        found[keys.events(process)] = m.Event
    return found


def owns(identity: str, key: str, keys: RunKeys) -> bool:
    """What the secured profile lets ``identity`` publish (the README's table)."""
    rest = key.removeprefix(keys.prefix + "/")
    if identity == SIMULATOR:
        return rest.startswith(("sim/", "truth/")) or rest == "events/sim"
    if identity in ROBOTS:
        own = {f"agent/{identity}/cmd", f"agent/{identity}/state", f"events/{identity}"}
        if identity == WATCHER:
            own.add("agent/watcher/perception")
        return rest in own or rest.startswith(f"agent/{identity}/role/")
    return False  # recorder, viewer: nothing


# ---- 1. no valid credentials: no session at all


def _client_file(tmp_path: Path, user: str | None, password: str | None) -> Path:
    auth = f'transport: {{ auth: {{ usrpwd: {{ user: "{user}", password: "{password}" }} }} }},'
    text = f'{{ mode: "client", {auth if user else ""} }}'
    path = tmp_path / "rogue.json5"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "how", ["wrong password", "unknown user", "no credentials", "template password"]
)
def test_a_session_without_valid_credentials_is_refused(
    how: str, secured_router: Router, tmp_path: Path
) -> None:
    assert secured_router.profile is not None
    if how == "template password":  # deploy/hosts as shipped, before the install step
        path = DEPLOY / "hosts" / "pusher_l.json5"
    else:
        user, password = {
            "wrong password": ("pusher_l", secured_router.profile.passwords["pusher_r"]),
            "unknown user": ("intruder", "whatever"),
            "no credentials": (None, None),
        }[how]
        path = _client_file(tmp_path, user, password)

    async def body() -> None:
        cfg = BusConfig(connect=(secured_router.endpoint,), config_file=str(path))
        with open_bus(cfg, asyncio.get_running_loop()):
            pass

    with pytest.raises(BusError, match="cannot open Zenoh session"):
        asyncio.run(body())


# ---- 2. a valid identity forging what it does not own


@pytest.mark.parametrize("rogue", PROCESSES)
def test_a_valid_identity_cannot_forge_commands_world_or_truth(
    rogue: str, any_router: Router, run_id: str
) -> None:
    keys = RunKeys(run_id)
    rng = random.Random(f"forge-{rogue}")
    types = catalogue(keys)
    forged = [message(k, t, rng) for k, t in types.items() if not owns(rogue, k, keys)] * 3
    forged = [(k, p + b" " * i) for i, (k, p) in enumerate(forged)]  # all distinct bytes
    own = [message(k, t, rng) for k, t in types.items() if owns(rogue, k, keys)]
    legit_identity = WATCHER if rogue == SIMULATOR else SIMULATOR
    legit_key = keys.state(WATCHER) if rogue == SIMULATOR else keys.clock
    control = [message(legit_key, types[legit_key], rng) for _ in range(2)]
    # Victims subscribe exactly as the real processes do.
    victims = {
        "recorder": [f"{keys.prefix}/**"],
        "sim": [keys.command(r) for r in ROBOTS],
        "pusher_l": [
            keys.pose("pusher_l"), keys.box_sensing("pusher_l"), keys.clock,
            keys.state(partner_of("pusher_l")), keys.perception, keys.summary,
            *(keys.role_renewal(r) for r in ROBOTS if r != "pusher_l"),
            *(keys.role_award(r) for r in ROBOTS if r != "pusher_l"),
        ],
        "watcher": [
            keys.pose(WATCHER), keys.lidar(WATCHER), keys.target(WATCHER), keys.clock,
            *(keys.role_renewal(r) for r in ROBOTS if r != WATCHER),
        ],
    }  # fmt: skip
    inboxes = {name: Inbox() for name in victims}

    async def body() -> None:
        loop = asyncio.get_running_loop()
        with ExitStack() as stack:
            for name, exprs in victims.items():
                bus = stack.enter_context(open_bus(any_router.config(name), loop))
                for expr in exprs:
                    bus.subscribe(expr, inboxes[name])
            legit = stack.enter_context(open_bus(any_router.config(legit_identity), loop))
            await publish_until_seen(legit, control[:1], inboxes["recorder"], "legit control")
            bad = stack.enter_context(open_bus(any_router.config(rogue), loop))
            if own:  # the rogue's own keys pass: its session and routes are up
                await publish_until_seen(bad, own, inboxes["recorder"], f"{rogue}'s own")
            else:
                await asyncio.sleep(0.5)
            for key, payload in forged:
                bad.put(key, payload)
            for key, payload in own:  # same session, same priority: these arrive after
                bad.put(key, payload + b"\n")
            await publish_until_seen(legit, control[1:], inboxes["recorder"], "legit control")
            if own:
                last = {p + b"\n" for _, p in own}
                await until(lambda: last <= inboxes["recorder"].payloads(), "own messages")
            await asyncio.sleep(SETTLE_S)

    asyncio.run(body())
    forged_bytes = {p for _, p in forged}
    delivered = {name: box.payloads() & forged_bytes for name, box in inboxes.items()}
    if any_router.profile is None:  # the plain router: everything forged reaches the recorder
        assert delivered["recorder"] == forged_bytes
        assert delivered["sim"], "forged commands reach the simulator without access control"
    else:
        assert delivered == {name: set() for name in victims}, {
            n: sorted({k for k, p in inboxes[n].got if p in forged_bytes}) for n in victims
        }


# ---- 3. ground truth never reaches an agent


@pytest.mark.parametrize("agent", ROBOTS)
def test_ground_truth_never_reaches_an_agent(
    agent: str, secured_router: Router, run_id: str
) -> None:
    keys = RunKeys(run_id)
    rng = random.Random(f"truth-{agent}")
    truth = [
        message(keys.truth, m.GroundTruth, rng),
        message(keys.world, m.WorldDescription, rng),
        message(keys.summary, m.RunSummary, rng),
    ]
    pose = [message(keys.pose(agent), m.RobotPose, rng)]
    own_input, asks_truth, asks_all, recorder = Inbox(), Inbox(), Inbox(), Inbox()

    async def body() -> None:
        loop = asyncio.get_running_loop()
        with ExitStack() as stack:
            bus = stack.enter_context(open_bus(secured_router.config(agent), loop))
            bus.subscribe(keys.pose(agent), own_input)
            bus.subscribe(f"{keys.prefix}/truth/**", asks_truth)
            bus.subscribe(
                keys.summary, asks_truth
            )  # what pushwatch.nodes.agent_shell.RunControl asks for
            # Pitfall: ** covers the agent's inputs too, but is included in no rule of its own, so
            # it is refused whole. (Its own session: the router filters what it sends to each
            # session, and a session hands what it receives to all its matching subscribers.)
            greedy = stack.enter_context(open_bus(secured_router.config(agent), loop))
            greedy.subscribe(f"{keys.prefix}/**", asks_all)
            rec = stack.enter_context(open_bus(secured_router.config("recorder"), loop))
            rec.subscribe(f"{keys.prefix}/truth/**", recorder)
            sim = stack.enter_context(open_bus(secured_router.config(SIMULATOR), loop))
            await publish_until_seen(sim, truth, recorder, "truth to the recorder")
            await publish_until_seen(sim, pose, own_input, f"{agent}'s own pose")
            await asyncio.sleep(SETTLE_S)

    asyncio.run(body())
    assert asks_truth.got == [] and asks_all.got == []
    assert {k for k, _ in own_input.got} == {keys.pose(agent)}


# ---- 4. the whole team on the secured profile, under attack


class Attacker(threading.Thread):
    """A valid identity (pusher_l) flooding forgeries during a run: pusher_r driven in circles
    at a far-future tick (the simulator would take it as pusher_r's answer for good), a false
    verdict that would stop every agent, and a teleported pose."""

    def __init__(self, cfg: BusConfig, keys: RunKeys) -> None:
        super().__init__(daemon=True)
        self.cfg, self.keys = cfg, keys
        self.stop = threading.Event()
        self.connected = threading.Event()
        self.sent = 0
        self.error: BaseException | None = None
        header = m.Header(sender="pusher_r", seq=10**9, tick=10**6, stamp_ns=0)
        spin = m.WheelCommand(header=header, robot="pusher_r", phi_l_radps=8.0, phi_r_radps=0.0)
        verdict = m.RunSummary(
            header=m.Header(sender="sim", seq=0, tick=1, stamp_ns=0), success=False,
            reason="forged", scenario="paper_static", sim_time_s=0.0, final_distance_m=99.0,
            mean_deviation_m=0.0, max_deviation_m=0.0, obstacle_collisions=0,
            wheel_limit_violations=0, ticks=1, seed=0, clock="lockstep", deterministic=True,
        )  # fmt: skip
        pose = m.RobotPose(
            header=m.Header(sender="sim", seq=0, tick=10**6, stamp_ns=0),
            robot="pusher_l",
            pose=m.Pose2(x_m=100.0, y_m=-100.0, theta_rad=3.0),
        )
        self.forged = [
            (keys.command("pusher_r"), codec.encode(spin)),
            (keys.summary, codec.encode(verdict)),
            (keys.pose("pusher_l"), codec.encode(pose)),
        ]

    def run(self) -> None:
        loop = asyncio.new_event_loop()
        try:
            with open_bus(self.cfg, loop) as bus:
                self.connected.set()
                while not self.stop.wait(0.005):
                    for key, payload in self.forged:
                        bus.put(key, payload)
                        self.sent += 1
        except BaseException as err:  # reported by the test
            self.error = err
            self.connected.set()
        finally:
            loop.close()


def run_team_under_attack(
    router: Router, procs: Processes, run_id: str, recording: Path, wait_for: tuple[str, ...]
) -> tuple[dict[str, int], Attacker]:
    attacker = Attacker(router.config("pusher_l"), RunKeys(run_id))
    attacker.start()
    try:
        assert attacker.connected.wait(WAIT_S) and attacker.error is None, attacker.error
        configs = None
        if router.profile is not None:
            configs = {name: router.profile.client_config(name) for name in TEAM}
        team = start_team(procs, run_id, router.endpoint, recording, configs=configs)
        codes = procs.wait([team[name] for name in wait_for])
    finally:
        attacker.stop.set()
        attacker.join(WAIT_S)
    assert attacker.error is None, attacker.error
    return codes, attacker


def forgeries_in(recording: Path, attacker: Attacker) -> list[str]:
    forged = {p for _, p in attacker.forged}
    return sorted({r.topic for r in iter_messages(recording) if r.payload in forged})


def test_the_secured_profile_completes_paper_static_under_attack(
    secured_router: Router, procs: Processes, run_id: str, tmp_path: Path
) -> None:
    recording = tmp_path / "run.mcap"
    codes, attacker = run_team_under_attack(secured_router, procs, run_id, recording, TEAM)

    assert codes == dict.fromkeys(TEAM, 0), procs.report()
    assert_delivered(recorded_summary(recording, run_id))
    assert attacker.sent > 300
    assert forgeries_in(recording, attacker) == []


def test_without_access_control_the_same_attack_reaches_the_team(
    plain_router: Router, procs: Processes, run_id: str, tmp_path: Path
) -> None:
    """The contrast: the attack above is real. Forgeries reach every subscriber; the false
    verdict alone ends the recording (and the agents) before the run could succeed."""
    recording = tmp_path / "run.mcap"
    _, attacker = run_team_under_attack(plain_router, procs, run_id, recording, ("recorder",))

    keys = RunKeys(run_id)
    assert forgeries_in(recording, attacker) == sorted({topic_of(k) for k, _ in attacker.forged})
    summary = topic_of(keys.summary)
    verdicts = [
        codec.decode(m.RunSummary, r.payload) for r in iter_messages(recording, keys=[summary])
    ]
    assert verdicts and not any(v.success for v in verdicts), verdicts
