"""No cross-talk between teams over the real bus (issue 14, item 6): a robot of team a, made
and wired as `pushwatch agent` makes it, hears its own team's messages and tokens, and not one
of team b's, though both teams' keys are published on the same router in the same run."""

from __future__ import annotations

import asyncio
import random

from bus_schemas import messages as m
from bus_schemas.keys import SIMULATOR, RunKeys
from pushwatch.bus.zenoh_bus import BusConfig, open_bus
from tests.bus.teams_world import Tap, team_keys, wired_robot
from tests.deploy.acl_helpers import message, until

B_ROBOTS = ["b_watcher", "b_pusher_l", "b_pusher_r"]


def test_a_robot_of_team_a_hears_nothing_of_team_b(router: str, run_id: str) -> None:
    async def main() -> None:
        loop = asyncio.get_running_loop()
        cfg = BusConfig(connect=(router,))
        a, b = RunKeys(run_id, "a"), RunKeys(run_id, "b")
        rng = random.Random("teams")
        with open_bus(cfg, loop) as bus, open_bus(cfg, loop) as other:
            tap = Tap(bus)
            wired_robot("a_pusher_l", run_id, tap)
            # team b's world, robots and tokens, on the same router and run
            for process in (SIMULATOR, *B_ROBOTS):
                other.declare_alive(b.alive(process))
            theirs = [k for k in team_keys(b, B_ROBOTS) if "/alive/" not in k]
            ours = message(a.state("a_pusher_r"), m.AgentState, rng)
            other.declare_alive(a.alive(SIMULATOR))
            # until team a's own state and token have arrived: routes and tokens are settled,
            # and team b's messages, published before each of ours, had every chance to come
            while not (ours[0] in tap.delivered and a.alive(SIMULATOR) in tap.delivered):
                for key in theirs:
                    other.put(key, message(key, m.Event, rng)[1])
                other.put(*ours)
                await asyncio.sleep(0.05)
            await until(lambda: a.alive(SIMULATOR) in tap.delivered, "team a's simulator token")
            for key in theirs:  # once more, after ours were heard
                other.put(key, message(key, m.Event, rng)[1])
            await bus.settle(0.3)
            heard_of_b = [key for key in tap.delivered if key.startswith(b.prefix + "/")]
            assert heard_of_b == []
            assert all(key.startswith(a.prefix + "/") for key in tap.delivered)

    asyncio.run(main())
