"""An agent's tick without the bus: what a watcher or pusher process spends per tick of a run.

A lockstep run of the scenario is recorded once (``pushwatch run --record``); then each agent
node (pushwatch/nodes) is rebuilt on a bus that only hands it, in log order, the recorded
payloads of the keys it subscribes to, and what it publishes is dropped. So the figure is the
agent's whole work per tick, zenoh apart: decoding (with validation), the shell's buffers
and readiness, the strategy's tick function, encoding what it says. Beside it, in the same run,
the strategy alone: the same tick function called on the very inputs the node gave it, one
after the other with the memory carried on, which is what the one-process harness pays.

CPU time of this process, best of ``--repeat`` rounds (the machine is shared: compare the
columns of one run, not runs of different hours). The clustering cache is emptied before each
pass, so that no pass is given the clusters the one before computed.

    .venv/bin/python benchmarks/bench_agent_tick.py [--scenario NAME] [--repeat R]
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents import strategy as core  # noqa: E402
from agents.strategy.clusters import _cluster_sorted  # noqa: E402
from benchmarks.bench_run import pushwatch_run  # noqa: E402
from bus_schemas.keys import PUSHER_LEFT, WATCHER, RunKeys  # noqa: E402
from bus_schemas.scenario import AgentView, load_agent_view  # noqa: E402
from pushwatch.nodes.agent_shell import crew_of  # noqa: E402
from pushwatch.nodes.pusher import Pusher  # noqa: E402
from pushwatch.nodes.watcher import Watcher  # noqa: E402
from pushwatch.recording.mcap_reader import RecordedMessage, iter_messages  # noqa: E402

Handler = Callable[[str, bytes], None]


class ReplayBus:
    """The part of the Bus an agent node uses: subscriptions kept by key, puts dropped."""

    faults = None

    def __init__(self) -> None:
        self.handlers: dict[str, Handler] = {}
        self.loop = asyncio.new_event_loop()

    def subscribe(self, key: str, handler: Handler) -> None:
        self.handlers[key] = handler

    def put(self, key: str, payload: bytes) -> None:
        pass

    def watch_alive(self, key: str, handler: Callable[[str, bool], None]) -> None:
        pass

    def declare_alive(self, key: str) -> None:
        pass


class RecordingPusher(Pusher):
    """A pusher that keeps the inputs of each decision, to replay them to the strategy alone."""

    def inputs_of(self, tick: int) -> core.PusherInputs:
        inputs = super().inputs_of(tick)
        self.seen.append(inputs)
        return inputs

    seen: list[core.PusherInputs]


class RecordingWatcher(Watcher):
    def readings_of(self, tick: int) -> core.WatcherReadings:
        readings = super().readings_of(tick)
        self.seen.append((tick, readings))
        return readings

    seen: list[tuple[int, core.WatcherReadings]]


def recorded(scenario: str, tmp: str) -> tuple[str, list[RecordedMessage]]:
    """A lockstep run's run id and every message it put on the bus, in log order."""
    path = str(Path(tmp) / "run.mcap")
    pushwatch_run(scenario, path)
    messages = list(iter_messages(path))
    # A recording's topics are run-independent ("/sim/clock"; the run id is in its metadata):
    # the nodes subscribe to the run's keys, so the topics are put under one run id again.
    run_id = "bench"
    prefix = RunKeys(run_id).prefix
    return run_id, [msgspec.structs.replace(msg, topic=prefix + msg.topic) for msg in messages]


def feed(node: Any, bus: ReplayBus, messages: list[RecordedMessage]) -> float:
    """Seconds the node takes to handle its keys' messages of the whole run."""
    mine = [(msg.topic, msg.payload, bus.handlers[msg.topic]) for msg in messages
            if msg.topic in bus.handlers]  # fmt: skip
    _cluster_sorted.cache_clear()
    started = time.process_time()
    for topic, payload, handler in mine:
        handler(topic, payload)
    return time.process_time() - started


def pusher_round(
    view: AgentView, run_id: str, messages: list[RecordedMessage]
) -> tuple[float, float, int]:
    bus = ReplayBus()
    node = RecordingPusher(bus, RunKeys(run_id), view, crew_of(view, PUSHER_LEFT), "left")  # type: ignore[arg-type]
    node.seen = []
    node.wire()
    whole = feed(node, bus, messages)
    memory = core.initial_pusher_memory(node.config)
    _cluster_sorted.cache_clear()
    started = time.process_time()
    for inputs in node.seen:
        memory = core.pusher_tick(node.config, inputs, memory).memory
    alone = time.process_time() - started
    bus.loop.close()
    return whole, alone, len(node.seen)


def watcher_round(
    view: AgentView, run_id: str, messages: list[RecordedMessage]
) -> tuple[float, float, int]:
    bus = ReplayBus()
    node = RecordingWatcher(bus, RunKeys(run_id), view, crew_of(view, WATCHER))  # type: ignore[arg-type]
    node.seen = []
    node.wire()
    whole = feed(node, bus, messages)
    memory = core.initial_watcher_memory(view.strategy)
    started = time.process_time()
    for tick, readings in node.seen:
        memory = core.watcher_tick(node.config, tick, readings, (), memory).memory
    alone = time.process_time() - started
    bus.loop.close()
    return whole, alone, len(node.seen)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper_static")
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    view = load_agent_view(args.scenario)
    with tempfile.TemporaryDirectory() as tmp:
        run_id, messages = recorded(args.scenario, tmp)
    table = Table(title=f"{args.scenario}: µs per tick, best of {args.repeat}")
    table.add_column("agent")
    table.add_column("ticks", justify="right")
    table.add_column("node (decode, shell, tick, encode)", justify="right")
    table.add_column("strategy tick alone", justify="right")
    for name, one_round in ((PUSHER_LEFT, pusher_round), (WATCHER, watcher_round)):
        rounds = [one_round(view, run_id, messages) for _ in range(args.repeat)]
        ticks = rounds[0][2]
        whole = min(r[0] for r in rounds) / ticks * 1e6
        alone = min(r[1] for r in rounds) / ticks * 1e6
        table.add_row(name, str(ticks), f"{whole:.1f}", f"{alone:.1f}")
    Console().print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
