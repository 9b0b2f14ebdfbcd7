"""Under the secured profile the recorder still sees the simulator come and go (its ACL lets it
follow liveliness tokens), so it ends its file when the simulator is gone."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

from bus_schemas.keys import SIMULATOR, RunKeys
from pushwatch.bus.security import Profile
from pushwatch.bus.zenoh_bus import BusConfig, open_bus, open_router
from pushwatch.recording import is_indexed
from tests.conftest import free_port
from tests.deploy.procs import Processes

BOUND_S = 3.0


async def _simulator_comes_and_goes(endpoint: str, config: Path, run_id: str) -> None:
    keys = RunKeys(run_id)
    loop = asyncio.get_running_loop()
    with open_bus(BusConfig(connect=(endpoint,), config_file=str(config)), loop) as sim:
        alive = asyncio.Event()
        sim.watch_alive(keys.alive("recorder"), lambda _k, up: alive.set() if up else None)
        sim.declare_alive(keys.alive(SIMULATOR))
        await asyncio.wait_for(alive.wait(), 30)
        await asyncio.sleep(1.0)  # the recorder has seen the simulator's token by now


def test_a_secured_recorder_ends_when_the_simulator_is_gone(
    secured: Profile, procs: Processes, run_id: str, tmp_path: Path
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    path = tmp_path / "secured.mcap"
    with open_router([endpoint], config_file=str(secured.router_config)):
        recorder = procs.pushwatch(
            "recorder", "record", str(path), "--run-id", run_id, "--connect", endpoint,
            "--zenoh-config", str(secured.client_config("recorder")),
            "--lost-timeout-s", str(BOUND_S),
        )  # fmt: skip
        asyncio.run(_simulator_comes_and_goes(endpoint, secured.client_config("sim"), run_id))
        gone = time.monotonic()
        code = procs.wait([recorder], BOUND_S + 5)["recorder"]
        took = time.monotonic() - gone
    assert code == 1, procs.report()
    assert BOUND_S - 0.5 <= took <= BOUND_S + 5
    assert "the simulator has been gone for 3" in recorder.output()
    assert is_indexed(path)
