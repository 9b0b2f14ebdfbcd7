"""Several teams behind one secured router (issue 14, item 6): the profile made from the
two-team scenario admits every process of both teams, whose run is delivered, and no robot
of one team may hear or forge the other team's keys, while a robot of that team hears them."""

from __future__ import annotations

import asyncio
import random
from contextlib import ExitStack
from pathlib import Path

from bus_schemas import messages as m
from bus_schemas.keys import SIMULATOR, RunKeys
from pushwatch.bus.security import install_secured_profile, scenario_members
from pushwatch.bus.zenoh_bus import Bus, BusConfig, open_bus, open_router
from tests.conftest import free_port
from tests.deploy.acl_helpers import Inbox, message, publish_until_seen
from tests.deploy.procs import DEPLOY, Processes, recorded_summary, start_team


def test_a_team_a_robot_neither_hears_nor_forges_team_bs_keys(run_id: str, tmp_path: Path) -> None:
    profile = install_secured_profile(DEPLOY, tmp_path / "etc", team=scenario_members("two_teams"))
    a, b = RunKeys(run_id, "a"), RunKeys(run_id, "b")
    rng = random.Random("two teams")
    a_clock = [message(a.clock, m.ClockTick, rng)]
    b_world = [message(b.clock, m.ClockTick, rng), message(b.pose("b_pusher_l"), m.RobotPose, rng)]
    b_state = [message(b.state("b_pusher_r"), m.AgentState, rng)]
    forged = [message(b.command("b_pusher_l"), m.WheelCommand, rng) for _ in range(3)]
    heard_by_a, heard_by_sim, control = Inbox(), Inbox(), Inbox()

    async def main() -> None:
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        loop = asyncio.get_running_loop()
        with ExitStack() as stack:
            stack.enter_context(open_router([endpoint], config_file=str(profile.router_config)))

            def bus(identity: str) -> Bus:
                cfg = BusConfig(
                    connect=(endpoint,), config_file=str(profile.client_config(identity))
                )
                return stack.enter_context(open_bus(cfg, loop))

            a_pusher, sim, b_pusher = bus("a_pusher_l"), bus(SIMULATOR), bus("b_pusher_l")
            for key in (a.clock, b.clock, b.pose("b_pusher_l"), b.state("b_pusher_r")):
                a_pusher.subscribe(key, heard_by_a)
            sim.subscribe(b.command("b_pusher_l"), heard_by_sim)
            b_pusher.subscribe(b.clock, control)  # team b's own robot hears team b's clock
            b_mate = bus("b_pusher_r")
            for key, payload in forged:
                a_pusher.put(key, payload)
            # until a's own clock and b's clock to b have arrived: the routes are up, and
            # everything of team b was published again and again meanwhile
            while not (
                a_clock[0][1] in heard_by_a.payloads() and b_world[0][1] in control.payloads()
            ):
                for key, payload in (*a_clock, *b_world):
                    sim.put(key, payload)
                for key, payload in b_state:
                    b_mate.put(key, payload)
                for key, payload in forged:
                    a_pusher.put(key, payload)
                await asyncio.sleep(0.05)
            await publish_until_seen(sim, a_clock, heard_by_a, "team a's clock to a_pusher_l")
            await asyncio.sleep(0.3)

    asyncio.run(main())
    theirs = {p for _, p in (*b_world, *b_state)}
    assert heard_by_a.payloads() & theirs == set()
    assert [k for k, _ in heard_by_a.got if k.startswith(b.prefix)] == []
    assert heard_by_sim.payloads() & {p for _, p in forged} == set()


def test_both_teams_run_through_their_secured_profile_and_deliver(
    procs: Processes, run_id: str, tmp_path: Path
) -> None:
    """Every process of two_teams on its own, through the router of the scenario's secured
    profile: each team's robots pass on their team's keys, and both boxes are delivered."""
    team = scenario_members("two_teams")
    profile = install_secured_profile(DEPLOY, tmp_path / "etc", team=team)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    recording = tmp_path / "run.mcap"
    robots = tuple(r.id for r in team)
    configs = {name: profile.client_config(name) for name in ("recorder", "sim", *robots)}
    with open_router([endpoint], config_file=str(profile.router_config)):
        started = start_team(
            procs, run_id, endpoint, recording, configs=configs, scenario="two_teams",
            robots=robots,
        )  # fmt: skip
        codes = procs.wait(list(started.values()))
    assert codes == dict.fromkeys(started, 0), procs.report()
    summary = recorded_summary(recording, run_id)
    assert summary.success and summary.reason == "every team's box delivered", summary
    assert summary.obstacle_collisions == 0 and summary.wheel_limit_violations == 0
    assert summary.deterministic
