"""`pushwatch replay`: republish a recording onto Zenoh, byte for byte, with its original timing.

Messages go out in log-time order, paced so that their spacing is the recorded spacing divided
by ``--rate``: log time is simulation time (:mod:`pushwatch.recording.log_time`), so ``--rate 1``
replays a lockstep run at 1× simulated time (files written before, whose log time is the wall
clock, replay at the speed they were recorded). Each topic is mapped back to its bus key
(``/sim/clock`` → ``pushwatch/<run-id>/sim/clock``, older files' whole-key topics alike), under
another run id by default (``<run-id>-replay``), so a replay never collides with a live run;
``--keep-keys`` publishes under the recorded run's keys instead. Derived channels that never
were on the bus (e.g. ``/foxglove/scene``) are not published.

A recording is read through once before anything is published (every chunk the selection needs
is decompressed and checked): a corrupt or cut one is one line and exit 2, with nothing sent
(half a run on the bus would be worse than none). Should the file change under a running replay
(``--loop``) and a chunk then fail, the replay stops there, saying how many messages it sent
(exit 1).
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from bus_schemas.keys import ROOT, check_chunk, matches
from pushwatch.argtypes import key_chunk, port_number
from pushwatch.bus import process
from pushwatch.bus.zenoh_bus import Bus, open_bus
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_reader import RecordedMessage, iter_messages
from pushwatch.recording.topics import read_run_topics

SLEEP_THRESHOLD_S = 0.001  # shorter waits are not worth a loop turn: publish right away


@dataclass(frozen=True)
class Selection:
    path: Path
    keys: tuple[str, ...]  # key expressions relative to the run prefix; empty = everything
    start_s: float | None
    end_s: float | None


def first_log_time_ns(path: Path) -> int | None:
    for msg in iter_messages(path):
        return msg.log_time_ns
    return None


def selected(sel: Selection, origin_ns: int) -> Iterator[tuple[RecordedMessage, str]]:
    """The recorded bus messages in the window, in log-time order, each with its key relative
    to the run's prefix (derived channels, which never were on the bus, are left out)."""
    start = None if sel.start_s is None else origin_ns + int(sel.start_s * 1e9)
    end = None if sel.end_s is None else origin_ns + int(sel.end_s * 1e9)
    keys = read_run_topics(sel.path).keys
    for msg in iter_messages(sel.path, keys=list(keys), start_ns=start, end_ns=end):
        relative = keys[msg.topic]
        if sel.keys and not any(matches(expr, relative) for expr in sel.keys):
            continue
        yield msg, relative


def check_selection(sel: Selection, origin_ns: int) -> int:
    """Read the selection through once, publishing nothing: how many messages it has, or
    :class:`RecordingError` at the first corrupt chunk."""
    return sum(1 for _ in selected(sel, origin_ns))


async def replay_once(bus: Bus, sel: Selection, origin_ns: int, rate: float, run_id: str) -> int:
    """Publish the selection once under ``pushwatch/<run_id>/``; how many messages went out."""
    count = 0
    started = time.monotonic()
    first: int | None = None
    prefix = f"{ROOT}/{run_id}/"
    try:
        for msg, relative in selected(sel, origin_ns):
            if first is None:
                first = msg.log_time_ns
            due = started + (msg.log_time_ns - first) / 1e9 / rate
            wait = due - time.monotonic()
            if wait > SLEEP_THRESHOLD_S:
                await asyncio.sleep(wait)
            bus.put(prefix + relative, msg.payload)
            count += 1
    except RecordingError as err:  # checked before, so the file changed since
        raise process.Failed(f"replay stopped after {count} messages: {err}") from None
    return count


async def serve(args: argparse.Namespace, sel: Selection, origin_ns: int, run_id: str) -> None:
    loop = asyncio.get_running_loop()
    with open_bus(process.bus_config(args), loop) as bus:
        await publish(bus, args, sel, origin_ns, run_id)


async def publish(
    bus: Bus, args: argparse.Namespace, sel: Selection, origin_ns: int, run_id: str
) -> None:
    """The replay on ``bus``: once the ``--wait-for`` processes are there, or after
    ``--settle``; again and again with ``--loop``."""
    if args.wait_for:
        await wait_for(bus, f"{ROOT}/{run_id}", args.wait_for)
    else:
        await asyncio.sleep(args.settle)  # let subscribers' declarations reach us first
    while True:
        count = await replay_once(bus, sel, origin_ns, args.rate, run_id)
        print(f"pushwatch replay: {count} messages published", file=sys.stderr)
        if not args.loop or count == 0:
            break
    await asyncio.sleep(0.2)  # let the last messages leave before the session closes


async def wait_for(bus: Bus, prefix: str, names: list[str]) -> None:
    """Until each of ``names`` holds its liveliness token ``<prefix>/alive/<name>``."""
    present: set[str] = set()
    changed = asyncio.Event()

    def on_alive(key: str, up: bool) -> None:
        name = key.rsplit("/", 1)[-1]
        if up:
            present.add(name)
        else:
            present.discard(name)
        changed.set()

    bus.watch_alive(f"{prefix}/alive/*", on_alive)
    print(f"pushwatch replay: waiting for {', '.join(names)}", file=sys.stderr, flush=True)
    while not set(names) <= present:
        changed.clear()
        await changed.wait()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE.mcap")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    parser.add_argument("--mode", choices=("client", "peer"), default="client")
    parser.add_argument("--listen", action="append", metavar="ENDPOINT")
    parser.add_argument("--zenoh-config", metavar="FILE")
    parser.add_argument("--parent-pid", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--rate", type=float, default=1.0, help="speed factor (2 = twice as fast)")
    parser.add_argument("--loop", action="store_true", help="start again at the end")
    parser.add_argument("--start", type=float, metavar="S", help="seconds into the recording")
    parser.add_argument("--end", type=float, metavar="S", help="seconds into the recording")
    parser.add_argument(
        "--keys", action="append", default=[], metavar="EXPR",
        help="key expression relative to the run prefix, e.g. 'agent/*/cmd' (repeatable)",
    )  # fmt: skip
    target = parser.add_mutually_exclusive_group()
    target.add_argument(
        "--run-id", help="publish under pushwatch/<run-id>/ (default <recorded>-replay)"
    )
    target.add_argument(
        "--keep-keys", action="store_true", help="publish under the recorded run's keys"
    )
    parser.add_argument(
        "--wait-for", action="append", default=[], type=key_chunk, metavar="PROCESS",
        help="publish once PROCESS holds its liveliness token under the replay's prefix "
        "(alive/PROCESS), e.g. a recorder or viewer attached from elsewhere (repeatable)",
    )  # fmt: skip
    parser.add_argument(
        "--view", nargs="?", const=8765, type=port_number, metavar="PORT",
        help="serve the replay live to Foxglove at ws://localhost:PORT (default 8765); with "
        "no --connect, the replay needs no router",
    )  # fmt: skip
    parser.add_argument(
        "--view-host", default="127.0.0.1", metavar="HOST",
        help="with --view: the address it listens on (0.0.0.0: every interface)",
    )  # fmt: skip
    parser.add_argument("--settle", type=float, default=0.5, help=argparse.SUPPRESS)


@dataclass(frozen=True)
class Plan:
    """A replay ready to go: what to publish, from when, under which run id."""

    sel: Selection
    origin_ns: int
    run_id: str

    @property
    def prefix(self) -> str:
        """``pushwatch/<run-id>``: where the replay publishes."""
        return f"{ROOT}/{self.run_id}"


def plan(args: argparse.Namespace) -> Plan | str:
    """The replay the arguments ask for, the recording read through once; or the one line
    that says why there is none (exit 2, nothing published)."""
    path = Path(args.file)
    if not args.rate > 0:
        return "--rate must be > 0"
    try:
        origin = first_log_time_ns(path)
        if origin is None:
            return f"{path} holds no messages"
        recorded_run = read_run_topics(path).run_id
        sel = Selection(path, tuple(args.keys), args.start, args.end)
        check_selection(sel, origin)
    except RecordingError as err:
        return f"{err}; nothing was published"
    if args.keep_keys:
        if recorded_run is None:
            return f"{path} does not say which run it holds; give --run-id instead of --keep-keys"
        return Plan(sel, origin, recorded_run)
    try:
        run_id = check_chunk(args.run_id or f"{recorded_run or 'run'}-replay")
    except ValueError as err:
        return str(err)
    return Plan(sel, origin, run_id)


def main(args: argparse.Namespace) -> int:
    ready = plan(args)
    if isinstance(ready, str):
        print(f"pushwatch replay: {ready}", file=sys.stderr)
        return 2
    return process.run(
        lambda: serve(args, ready.sel, ready.origin_ns, ready.run_id), args.parent_pid
    )
