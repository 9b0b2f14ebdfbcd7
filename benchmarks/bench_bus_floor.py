"""The bus floor of the main job: what `pushwatch run paper_static` costs with no work in it.

The same four processes on the same topology as `pushwatch run` (the simulator is a Zenoh
router, the three agents are its clients), the same bus layer (``pushwatch.bus``: the asyncio
bridge, validated decoding of every message received) and the very bytes of a real run, read
back from its recording: per tick the simulator puts what it put that tick and waits for the
three wheel commands; each agent waits for the inputs the real agent waits for (its own
sensors and the clock of the tick; a pusher also the partner's state and the perception of
the tick before), decodes each, and puts what the real agent put that tick, in one burst. No
physics, no sensors, no strategy: what is left is the price of the lockstep exchange itself.

A second floor puts the same bytes bundled: one message per robot and tick from the
simulator (its sensors with the clock inside) and one per agent and tick (its state and
command; the watcher's perception apart), as a protocol built for fewer messages would;
each part is still decoded with its own validating decoder. A third is the least any
lockstep run of four processes can exchange: one message from the simulator to each agent
(the clock) and one back (the command).

Two half floors split the real run's time between its sides: the real simulator with the
agents replayed, and the simulator replayed with the real agents (the replayed bytes are the
run's own, so the real side sees and decides exactly what it did in the run).

Beside them, in the same run and alternating with them: the real distributed run and the
same world and strategy in one process with no bus. The real run cannot be faster than its
floor plus the work on its critical path; the table says how far a target such as a real-time
factor of 60 (1.67 ms per tick at 10 Hz) is from what this machine allows.

    .venv/bin/python benchmarks/bench_bus_floor.py [--repeat N] [--scenario NAME]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import socket
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.bench_run import baseline, figure, median, pushwatch_run  # noqa: E402
from bus_schemas import codec  # noqa: E402
from bus_schemas import messages as m  # noqa: E402
from bus_schemas.keys import PUSHERS, ROBOTS, WATCHER, partner_of, relative_key  # noqa: E402
from pushwatch.bus.zenoh_bus import Bus, BusConfig, open_bus  # noqa: E402
from pushwatch.recording.mcap_reader import iter_messages  # noqa: E402

CONTROL_PERIOD_S = 0.1  # paper_static's 10 Hz: the real-time factor of a tick time
PATTERNS = ("pushwatch", "bundled", "minimal")
BUNDLE_SUFFIXES = ("/frame", "/tick")  # keys of the bundled floor: one message per sender
AGENT_START_TIMEOUT_S = 60.0


class _Headed(m.Struct, frozen=True, kw_only=True, forbid_unknown_fields=False):
    """Only the header of a message: enough to know the tick it belongs to."""

    header: m.Header


# ---- the script: a real run's payloads by sender and tick


Script = dict[int, list[tuple[str, bytes]]]  # tick -> [(key relative to the run, payload)]


def relative(topic: str) -> str | None:
    """``/sim/clock`` (or an older file's ``pushwatch/<run-id>/sim/clock``) -> ``sim/clock``;
    None for a derived channel (not bus)."""
    return relative_key(topic)


def load_script(path: str, sender: str, pattern: str) -> Script:
    """What ``sender`` put per tick in the recording, in the order it put it."""
    script: Script = defaultdict(list)
    for rec in iter_messages(path):
        key = relative(rec.topic)
        if key is None or not wanted(key, sender, pattern):
            continue
        tick = codec.decode(_Headed, rec.payload).header.tick
        script[tick].append((key, rec.payload))
    if pattern == "bundled":
        return {tick: bundle(sender, items) for tick, items in script.items()}
    return dict(script)


def bundle(sender: str, items: list[tuple[str, bytes]]) -> list[tuple[str, bytes]]:
    """A tick's messages in fewer messages: what a protocol with a sensor frame per robot (the
    clock inside) and one message per agent and tick (state and command; the perception, which
    only the pushers read, apart) would put."""
    groups: dict[str, dict[str, msgspec.Raw]] = defaultdict(dict)
    loose: list[tuple[str, bytes]] = []
    for key, payload in items:
        if sender != "sim" and key != "agent/watcher/perception":
            groups[f"agent/{sender}/tick"][key] = msgspec.Raw(payload)
        elif key == "sim/clock":
            for robot in ROBOTS:
                groups[f"sim/{robot}/frame"][key] = msgspec.Raw(payload)
        elif key.startswith("sim/"):
            groups[f"sim/{key.split('/')[1]}/frame"][key] = msgspec.Raw(payload)
        else:
            loose.append((key, payload))  # ground truth and perception: on their own keys
    bundles = [(key, msgspec.json.encode(parts)) for key, parts in groups.items()]
    # The order of the real senders: the simulator's truth after the sensors, the watcher's
    # perception before its command.
    return bundles + loose if sender == "sim" else loose + bundles


_PARTS = msgspec.json.Decoder(dict[str, msgspec.Raw])


def unbundle(payload: bytes, prefix: str) -> list[m.Message]:
    """Every message of a bundle, decoded with its own validating decoder."""
    out = []
    for key, raw in _PARTS.decode(payload).items():
        kind = codec.type_for_key(prefix + key)
        assert kind is not None, key
        out.append(codec.decode(kind, raw))
    return out


def wanted(key: str, sender: str, pattern: str) -> bool:
    parts = key.split("/")
    if sender == "sim":
        if pattern == "minimal":
            return key == "sim/clock"
        return parts[0] == "sim" or key == "truth/state"
    if parts[:2] != ["agent", sender]:
        return False
    return pattern != "minimal" or parts[2] == "cmd"


# ---- the processes


@dataclass
class Inputs:
    """Which keys of which tick have arrived, and a callback when anything did."""

    arrived: dict[int, set[str]] = field(default_factory=lambda: defaultdict(set))
    rejected: int = 0

    def handler(
        self, key: str, prefix: str, on_any: Callable[[], None]
    ) -> Callable[[str, bytes], None]:
        """For one key (a decoder of its type, as each real subscription has)."""
        rel = key[len(prefix) :]
        kind = codec.type_for_key(key)
        assert kind is not None or rel.endswith(BUNDLE_SUFFIXES), key

        def on_message(_key: str, payload: bytes) -> None:
            try:
                msgs = [codec.decode(kind, payload)] if kind else unbundle(payload, prefix)
            except codec.DecodeError:
                self.rejected += 1
                return
            self.arrived[msgs[-1].header.tick].add(rel)
            on_any()

        return on_message


def needs(agent: str, pattern: str, tick: int) -> list[tuple[int, str]]:
    """(tick, key) pairs the real agent waits for before it answers ``tick``."""
    if pattern == "minimal":
        return [(tick, "sim/clock")]
    if pattern == "bundled":
        shared = [f"agent/{partner_of(agent)}/tick", "agent/watcher/perception"]
        before = [(tick - 1, key) for key in shared] if agent in PUSHERS and tick > 0 else []
        return [(tick, f"sim/{agent}/frame"), *before]
    own = ["pose", "lidar", "target"] if agent == WATCHER else ["pose", "box"]
    wait = [(tick, f"sim/{agent}/{kind}") for kind in own] + [(tick, "sim/clock")]
    if agent in PUSHERS and tick > 0:
        wait += [
            (tick - 1, f"agent/{partner_of(agent)}/state"),
            (tick - 1, "agent/watcher/perception"),
        ]
    return wait


def subscriptions(agent: str, pattern: str) -> list[str]:
    """The keys the real agent subscribes to (those it waits for; not the summary, tokens)."""
    return sorted({key for _, key in needs(agent, pattern, 1)})


@dataclass
class FloorAgent:
    """An agent with its work taken out: waits as the real one waits, puts what it put."""

    bus: Bus
    role: str
    pattern: str
    script: Script
    prefix: str
    inputs: Inputs = field(default_factory=Inputs)
    done: asyncio.Event = field(default_factory=asyncio.Event)
    next_tick: int = 0
    cpu_at_tick0_s: float = 0.0
    wall_at_tick0_s: float = 0.0

    def step(self) -> None:
        last = max(self.script)
        while self.next_tick <= last:
            tick = self.next_tick
            waits = needs(self.role, self.pattern, tick)
            if not all(key in self.inputs.arrived[t] for t, key in waits):
                return
            if tick == 0:
                self.cpu_at_tick0_s = time.process_time()
                self.wall_at_tick0_s = time.perf_counter()
            self.inputs.arrived.pop(tick - 2, None)
            for key, payload in self.script.get(tick, []):  # one burst, as the real agent's
                self.bus.put(self.prefix + key, payload)
            self.next_tick = tick + 1
        self.done.set()


async def agent_main(args: argparse.Namespace) -> None:
    script = load_script(args.mcap, args.role, args.pattern)
    prefix = f"pushwatch/{args.run_id}/"
    cfg = BusConfig(mode="client", connect=[args.endpoint], extra={"connect/timeout_ms": 60000})
    with open_bus(cfg, asyncio.get_running_loop()) as bus:
        agent = FloorAgent(bus, args.role, args.pattern, script, prefix)
        for key in subscriptions(args.role, args.pattern):
            bus.subscribe(prefix + key, agent.inputs.handler(prefix + key, prefix, agent.step))
        bus.declare_alive(f"{prefix}alive/{args.role}")
        await agent.done.wait()
        row = {
            "role": args.role,
            "cpu_s": time.process_time() - agent.cpu_at_tick0_s,
            "wall_s": time.perf_counter() - agent.wall_at_tick0_s,
            "ticks": max(script),  # from its tick 0 to its last: the sim's last tick is unanswered
            "rejected": agent.inputs.rejected,
        }
        print(json.dumps(row))
        await asyncio.sleep(0.2)  # let the last command leave


async def sim_main(args: argparse.Namespace) -> None:
    script = load_script(args.mcap, "sim", args.pattern)
    ticks = sorted(script)
    prefix = f"pushwatch/{args.run_id}/"
    loop = asyncio.get_running_loop()
    with open_bus(BusConfig(mode="router", listen=[args.endpoint]), loop) as bus:
        answered: dict[int, set[str]] = defaultdict(set)
        wake = asyncio.Event()
        alive: set[str] = set()

        def on_command(key: str, payload: bytes) -> None:
            if args.pattern == "bundled":  # the agent's whole tick: the command is in it
                msgs = unbundle(payload, prefix)
                cmd = next(c for c in msgs if isinstance(c, m.WheelCommand))
            else:
                cmd = codec.decode(m.WheelCommand, payload)
            answered[cmd.header.tick].add(cmd.robot)
            wake.set()

        def on_alive(key: str, is_alive: bool) -> None:
            (alive.add if is_alive else alive.discard)(key.rsplit("/", 1)[-1])
            wake.set()

        answers = "tick" if args.pattern == "bundled" else "cmd"
        bus.subscribe(f"{prefix}agent/*/{answers}", on_command)
        bus.watch_alive(f"{prefix}alive/*", on_alive)
        deadline = time.monotonic() + AGENT_START_TIMEOUT_S
        while not set(ROBOTS) <= alive:
            if time.monotonic() > deadline:
                raise SystemExit("floor: the agents did not come up")
            wake.clear()
            await asyncio.wait_for(wake.wait(), AGENT_START_TIMEOUT_S)
        await asyncio.sleep(0.3)  # every subscription is declared on the router by now
        started, cpu0 = time.perf_counter(), time.process_time()
        for tick in ticks:
            for key, payload in script[tick]:
                bus.put(prefix + key, payload)
            if tick == ticks[-1]:
                break  # the real run ends at the verdict: nobody answers the last tick
            while len(answered[tick]) < len(ROBOTS):
                wake.clear()
                await wake.wait()
            answered.pop(tick)
        wall = time.perf_counter() - started
        cpu = time.process_time() - cpu0
        print(json.dumps({"role": "sim", "ticks": len(ticks) - 1, "wall_s": wall, "cpu_s": cpu}))


def process_main(args: argparse.Namespace) -> int:
    body = sim_main if args.role == "sim" else agent_main
    asyncio.run(body(args))
    return 0


# ---- the orchestra


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def floor(mcap: str, pattern: str, real: str | None = None, scenario: str = "") -> dict[str, Any]:
    """One floor run. ``real``: "sim" or "agents" runs that side as the real processes (the
    other side replays its bytes), which splits the real run's time between the two."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run_id = f"floor-{pattern}-{time.monotonic_ns()}"
    common = ["--mcap", mcap, "--pattern", pattern, "--endpoint", endpoint, "--run-id", run_id]
    me = [sys.executable, str(Path(__file__).resolve()), "--process"]
    pushwatch = [sys.executable, "-m", "pushwatch"]
    bus = ["--run-id", run_id]
    sim_cmd = (
        [*pushwatch, "sim", scenario, *bus, "--mode", "router", "--listen", endpoint]
        if real == "sim"
        else [*me, "sim", *common]
    )
    agent_cmds = [
        [
            *pushwatch,
            "agent",
            role,
            scenario,
            *bus,
            "--connect",
            endpoint,
            "--connect-timeout-s",
            "60",
        ]
        if real == "agents"
        else [*me, role, *common]
        for role in ROBOTS
    ]
    procs = [
        subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, cwd=ROOT)
        for cmd in (sim_cmd, *agent_cmds)
    ]
    try:
        if real == "agents":  # real agents run until a summary comes: the floor sends none
            outs = [procs[0].communicate(timeout=120)[0]]
            for p in procs[1:]:
                p.terminate()
                p.communicate(timeout=30)
        else:
            outs = [p.communicate(timeout=120)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    if any(p.returncode != 0 for p in procs):
        raise SystemExit(f"floor ({pattern}) failed: exit codes {[p.returncode for p in procs]}")
    rows = {row["role"]: row for row in map(_result_line, outs) if row}
    timer = rows["sim"] if "sim" in rows else max(rows.values(), key=lambda r: r["wall_s"])
    ticks = timer["ticks"]
    per_tick = timer["wall_s"] / ticks
    result = {"ms_per_tick": per_tick * 1e3, "real_time_factor": CONTROL_PERIOD_S / per_tick}
    if real is None:
        result["cpu_ms_per_tick"] = sum(r["cpu_s"] for r in rows.values()) / ticks * 1e3
        for role, row in rows.items():
            result[f"{role}_cpu_ms_per_tick"] = row["cpu_s"] / ticks * 1e3
    return result


def _result_line(output: str) -> dict[str, Any]:
    """A floor process's figures: its one JSON line (Zenoh may log around it)."""
    lines = [line for line in output.splitlines() if line.startswith('{"role"')]
    row: dict[str, Any] = json.loads(lines[-1]) if lines else {}  # {}: a real process
    return row


def real_run(scenario: str, record: str | None = None) -> dict[str, Any]:
    summary = pushwatch_run(scenario, record)
    # The run's CPU figures cover each process's whole life (imports, session, start-up): not
    # comparable per tick, so only the time of the ticks themselves is taken.
    return {
        "ms_per_tick": figure(summary, "stepping_s") / figure(summary, "ticks") * 1e3,
        "real_time_factor": figure(summary, "real_time_factor"),
    }


def one_process(scenario: str) -> dict[str, Any]:
    result = baseline(scenario)
    return {
        "ms_per_tick": 1e3 / result["ticks_per_s"],
        "real_time_factor": result["real_time_factor"],
    }


def report(columns: dict[str, list[dict[str, Any]]], repeat: int) -> None:
    from rich.console import Console
    from rich.table import Table

    figures = [
        ("ms_per_tick", "wall ms/tick", "{:.2f}"),
        ("real_time_factor", "RTF", "{:.1f}"),
        ("cpu_ms_per_tick", "CPU ms/tick", "{:.2f}"),
        ("sim_cpu_ms_per_tick", "sim", "{:.2f}"),
        *[(f"{r}_cpu_ms_per_tick", r, "{:.2f}") for r in ROBOTS],
    ]
    table = Table(title=f"per control tick, median of {repeat} (CPU: all threads, ticks only)")
    table.add_column("setup")
    for _, label, _ in figures:
        table.add_column(label, justify="right")
    for name, rows in columns.items():
        cells = [
            fmt.format(median(rows, key)) if key in rows[0] else "-" for key, _, fmt in figures
        ]
        table.add_row(name, *cells)
    Console(width=120).print(table)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--scenario", default="paper_static")
    parser.add_argument("--process", choices=("sim", *ROBOTS), dest="role", help=argparse.SUPPRESS)
    parser.add_argument("--mcap", help=argparse.SUPPRESS)
    parser.add_argument("--pattern", choices=PATTERNS, help=argparse.SUPPRESS)
    parser.add_argument("--endpoint", help=argparse.SUPPRESS)
    parser.add_argument("--run-id", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role:
        return process_main(args)
    columns: dict[str, list[dict[str, Any]]] = {
        "real run (4 processes)": [],
        "floor: same bytes, no work": [],
        "floor: same bytes, bundled": [],
        "floor: 1 message each way": [],
        "real simulator, replayed agents": [],
        "replayed simulator, real agents": [],
        "1 process, no bus": [],
    }
    runs = list(columns.values())
    with tempfile.TemporaryDirectory() as tmp:
        mcap = str(Path(tmp) / "script.mcap")
        real_run(args.scenario, record=mcap)  # the bytes the floors replay (not timed)
        for _ in range(args.repeat):
            runs[0].append(real_run(args.scenario))
            runs[1].append(floor(mcap, "pushwatch"))
            runs[2].append(floor(mcap, "bundled"))
            runs[3].append(floor(mcap, "minimal"))
            runs[4].append(floor(mcap, "pushwatch", real="sim", scenario=args.scenario))
            runs[5].append(floor(mcap, "pushwatch", real="agents", scenario=args.scenario))
            runs[6].append(one_process(args.scenario))
    report(columns, args.repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
