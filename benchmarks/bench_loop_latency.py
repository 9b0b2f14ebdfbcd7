"""Control-loop latency: perception published -> the command that uses it, at the simulator's side.

Three deployments of `paper_static` in lockstep, each recorded:
1. embedded: `pushwatch run` on loopback (its router in the launcher);
2. hosts: every process in its own network namespace, clients of `pushwatch router` over TCP
   on a veth bridge (the multi-host layout of deploy/README.md);
3. secured: as 2, with user/password authentication and the ACL of deploy/router-secured.json5.

From each recording: for every tick k, the watcher's perception of k is received by the
recorder at t_p; each pusher's command of k + 1 (the first to use that perception) at t_c;
the latency is t_c - t_p. Both times come from the same receiver's clock. Also the round trip
of a tick (clock of k published -> the last command of k received). Needs root (namespaces).

    sudo .venv/bin/python benchmarks/bench_loop_latency.py
"""

from __future__ import annotations

import secrets
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bus_schemas import codec  # noqa: E402
from bus_schemas import messages as m  # noqa: E402
from bus_schemas.keys import PUSHERS, ROBOTS, RunKeys, topic_of  # noqa: E402
from pushwatch.bus.security import install_secured_profile  # noqa: E402
from pushwatch.launch.spec import RunSpec, command  # noqa: E402
from pushwatch.recording import iter_messages  # noqa: E402
from tests.deploy.netns import Lab, NetnsUnavailable, check_available  # noqa: E402
from tests.deploy.procs import DEPLOY, TEAM, Processes, start_team  # noqa: E402


def latencies(path: Path, run_id: str) -> tuple[list[float], list[float]]:
    keys = RunKeys(run_id)
    perception_topic, clock_topic = topic_of(keys.perception), topic_of(keys.clock)
    # Times are when the recorder received each message: publish time (log time is simulation
    # time, pushwatch/recording/README.md).
    perception: dict[int, int] = {}
    clock: dict[int, int] = {}
    commands: dict[tuple[str, int], int] = {}
    for msg in iter_messages(path):
        kind = codec.type_for_topic(msg.topic)
        if kind is None:
            continue
        tick = codec.decode(kind, msg.payload).header.tick
        if msg.topic == perception_topic:
            perception[tick] = msg.publish_time_ns
        elif msg.topic == clock_topic:
            clock[tick] = msg.publish_time_ns
        elif kind is m.WheelCommand:
            commands[(msg.topic.split("/")[-2], tick)] = msg.publish_time_ns
    use = [
        (commands[(p, k + 1)] - t) / 1e6
        for k, t in perception.items()
        for p in PUSHERS
        if (p, k + 1) in commands
    ]
    loop = [
        (max(commands[(r, k)] for r in ROBOTS) - t) / 1e6
        for k, t in clock.items()
        if all((r, k) in commands for r in ROBOTS)
    ]
    return use, loop


def embedded(folder: Path) -> tuple[Path, str]:
    run_id = f"lat-{secrets.token_hex(3)}"
    path = folder / "embedded.mcap"
    spec = RunSpec(scenario="paper_static", recording_path=str(path), run_id=run_id, progress=False)
    subprocess.run(command(spec), cwd=ROOT, check=True, capture_output=True)
    return path, run_id


def across_hosts(folder: Path, secured: bool) -> tuple[Path, str]:
    run_id = f"lat-{secrets.token_hex(3)}"
    path = folder / ("secured.mcap" if secured else "hosts.mcap")
    lab = Lab(hosts=TEAM)
    procs = Processes(folder / f"logs-{run_id}")
    try:
        lab.build()
        endpoint = f"tcp/{lab.ip_of(Lab.ROUTER)}:7447"
        router_args = ["router", "--listen", endpoint]
        configs = None
        if secured:
            profile = install_secured_profile(DEPLOY, folder / f"etc-{run_id}")
            router_args += ["--zenoh-config", str(profile.router_config)]
            configs = {name: profile.client_config(name) for name in TEAM}
        router = procs.pushwatch("router", *router_args, prefix=lab.exec_prefix(Lab.ROUTER))
        procs.wait_for_output(router, "listening on")
        team = start_team(
            procs, run_id, endpoint, path, configs=configs,
            prefixes={name: lab.exec_prefix(name) for name in TEAM},
        )  # fmt: skip
        codes = procs.wait(list(team.values()))
        if any(codes.values()):
            raise SystemExit(f"run failed: {codes}\n{procs.report()}")
    finally:
        procs.stop_all()
        lab.destroy()
    return path, run_id


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def main() -> int:
    try:
        check_available()
        can_netns = True
    except NetnsUnavailable as err:
        print(f"network namespaces unavailable ({err}): only the embedded case", file=sys.stderr)
        can_netns = False
    table = Table(title="paper_static, lockstep: latency at the recorder [ms]")
    for col in ("deployment", "perception->command p50", "p99", "tick round trip p50", "p99"):
        table.add_column(col, justify="right")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cases = ["embedded (loopback, launcher's router)"]
        if can_netns:
            cases += ["hosts (netns, router over TCP)", "hosts, secured (auth + ACL)"]
        for name in cases:
            if name.startswith("embedded"):
                path, run_id = embedded(folder)
            else:
                path, run_id = across_hosts(folder, secured="secured" in name)
            use, loop = latencies(path, run_id)
            table.add_row(
                name, f"{statistics.median(use):.2f}", f"{pct(use, 0.99):.2f}",
                f"{statistics.median(loop):.2f}", f"{pct(loop, 0.99):.2f}",
            )  # fmt: skip
    Console().print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
