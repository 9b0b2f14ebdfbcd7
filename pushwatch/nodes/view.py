"""The view node: a run's keys, live or replayed, in Foxglove over its WebSocket protocol.

``pushwatch view --run-id ID|--latest [--connect ENDPOINT] [--port 8765]`` subscribes to
everything under the run's prefix and serves it with the foxglove-sdk's WebSocket server
(:mod:`pushwatch.viz.foxglove_ws`): one channel per key, under the topic a recording gives it
(``/sim/clock``: no run id, so one layout fits both), with its JSON Schema, and the derived
``/foxglove/scene`` (:mod:`pushwatch.viz.live_view` says what and how often). Open Foxglove or
Lichtblick at ``ws://localhost:8765``. ``pushwatch run --view`` and ``pushwatch replay --view``
start it alongside, as a process of its own or as a node of a composed run (:func:`body`).

The view never holds up the run: it publishes nothing; its Zenoh callbacks only hand the
messages to the loop (the Bus); on the loop, each message costs a dict look-up and the SDK's
``log``, which queues it per subscribed client and returns (the SDK drops a slow client's
oldest messages, never blocks); the scene is built only while someone watches it, at most 30
times a wall-clock second. ``benchmarks/bench_view.py`` measures what it costs a run.

Its liveliness token (``alive/view``) is declared once it listens to the bus and its server is
up: a run started with ``--view`` waits for it before tick 0, so the view sees the world
description, which is published once. It ends, one line on stderr, when the run has ended
(the summary), after at most :data:`END_LINGER_S` more for its clients to take the last
channels (at once when every client holds every channel); ``--stay`` keeps it serving until
SIGINT/SIGTERM (``replay --loop``); and when the run's simulator has been gone
``--lost-timeout-s`` without a summary.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

from bus_schemas.files import ConfigError
from bus_schemas.keys import ROOT, SIMULATOR, VIEW, RunKeys
from pushwatch.argtypes import key_chunk, port_number
from pushwatch.bus import process
from pushwatch.bus.zenoh_bus import Bus
from pushwatch.nodes.recorder import DEFAULT_LOST_TIMEOUT_S, Others, Presence
from pushwatch.viz.foxglove_ws import WebSocketSink
from pushwatch.viz.live_view import LiveView

DEFAULT_PORT = 8765
DEFAULT_HOST = "127.0.0.1"
LINGER_AFTER_SUMMARY_S = 0.5  # for the others' last messages (the ends), as the recorder does
END_LINGER_S = 2.0  # after that, at most this long for the clients to take the last channels
FLUSH_S = 0.2  # the SDK's queues are written out before the server closes (it drops the rest)
POLL_S = 0.01
PRESENCE_POLL_S = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--run-id", type=key_chunk, help="the run to show: pushwatch/<run-id>/")
    which.add_argument(
        "--latest", action="store_true",
        help="the newest run whose simulator is live (the greatest run id if several; "
        "the next to start if none)",
    )  # fmt: skip
    parser.add_argument(
        "--connect", action="append", default=[], metavar="ENDPOINT",
        help=f"Zenoh endpoint of a router to join (repeatable; default {process.DEFAULT_ENDPOINT})",
    )  # fmt: skip
    parser.add_argument("--mode", choices=("client", "peer"), default="client")
    parser.add_argument("--listen", action="append", metavar="ENDPOINT")
    parser.add_argument("--zenoh-config", metavar="FILE", help="Zenoh JSON5 config")
    add_server_arguments(parser)
    parser.add_argument(
        "--stay", action="store_true", help="keep serving after the run's end, until Ctrl-C"
    )
    parser.add_argument(
        "--lost-timeout-s", type=process.positive_seconds, default=DEFAULT_LOST_TIMEOUT_S,
        metavar="S", help="end once the run's simulator has been gone this long, with no summary",
    )  # fmt: skip
    parser.add_argument("--parent-pid", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--connect-timeout-s", type=float, help=argparse.SUPPRESS)


def add_server_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--port", type=port_number, default=DEFAULT_PORT,
        help=f"the Foxglove WebSocket server's port (default {DEFAULT_PORT}; 0: any free one)",
    )  # fmt: skip
    parser.add_argument(
        "--host", default=DEFAULT_HOST,
        help=f"the address it listens on (default {DEFAULT_HOST}; 0.0.0.0: every interface)",
    )  # fmt: skip


async def latest_run(bus: Bus) -> str:
    """The run to show for ``--latest``: of the runs whose simulator holds its token now, the
    greatest id (pushwatch's own ids, ``run-YYYYmmdd-HHMMSS-…``, sort by their start); if
    there is none, the first whose simulator appears."""
    pattern = f"{ROOT}/*/alive/{SIMULATOR}"
    live = sorted(key.split("/")[1] for key in await bus.query_alive(pattern))
    if live:
        return live[-1]
    found: asyncio.Future[str] = bus.loop.create_future()

    def on_alive(key: str, up: bool) -> None:
        if up and not found.done():
            found.set_result(key.split("/")[1])

    bus.watch_alive(pattern, on_alive)
    return await found


@contextmanager
def _server(
    view_of: list[LiveView], args: argparse.Namespace, run_id: str
) -> Iterator[WebSocketSink]:
    """The SDK's server; its subscription reports go to the loop (they come on its threads)."""
    loop = asyncio.get_running_loop()

    def on_subscription(client: int, channel: int, subscribed: bool) -> None:  # SDK thread
        def apply() -> None:
            if view_of:
                view_of[0].on_subscription(client, channel, subscribed, time.time_ns())

        with contextlib.suppress(RuntimeError):  # the loop is closed: nobody is watching
            loop.call_soon_threadsafe(apply)

    try:
        sink = WebSocketSink(
            host=args.host, port=args.port, name=f"pushwatch {run_id}",
            on_subscription=on_subscription,
        )  # fmt: skip
    except Exception as err:  # the SDK's error for a port in use, an unusable host, ...
        raise ConfigError(f"cannot serve Foxglove on {args.host}:{args.port}: {err}") from None
    try:
        yield sink
    finally:
        sink.stop()


async def serve(args: argparse.Namespace, opener: process.BusOpener) -> str:
    """Serve the run until it has ended (or for ever with ``--stay``); returns why it ended."""
    loop = asyncio.get_running_loop()
    with opener(args, loop) as bus:
        run_id = args.run_id or await latest_run(bus)
        keys = RunKeys(run_id)
        holder: list[LiveView] = []
        with _server(holder, args, run_id) as sink:
            view = LiveView(keys, sink)
            holder.append(view)
            port = sink.port
            print(
                f"pushwatch view: run {run_id} on ws://{_shown(args.host)}:{port} "
                "(Foxglove: Open connection → Foxglove WebSocket)",
                file=sys.stderr,
                flush=True,
            )
            return await _watch(bus, keys, args, view)


def _shown(host: str) -> str:
    return "localhost" if host in ("127.0.0.1", "0.0.0.0", "::", "") else host


async def _watch(bus: Bus, keys: RunKeys, args: argparse.Namespace, view: LiveView) -> str:
    loop = asyncio.get_running_loop()
    ended = asyncio.Event()

    def on_batch(batch: list[tuple[str, bytes]]) -> None:
        view.on_batch(batch, time.time_ns())
        if view.summary_seen:
            ended.set()

    presence = Presence(args.lost_timeout_s)
    bus.watch_alive(keys.alive(SIMULATOR), lambda _k, up: presence.on_sim(up, time.monotonic()))
    others = Others(keys.alive(VIEW))
    bus.watch_alive(keys.all_alive, others.on_alive)
    bus.subscribe_batches(keys.everything, on_batch)
    bus.declare_alive(keys.alive(VIEW))  # only now: a run with --view waits for this

    async def until_lost() -> str:
        while True:
            why = presence.lost(time.monotonic())
            if why is not None:
                return why
            await asyncio.sleep(PRESENCE_POLL_S)

    lost = asyncio.ensure_future(until_lost())
    try:
        while True:
            summary = asyncio.ensure_future(ended.wait())
            await asyncio.wait((summary, lost), return_when=asyncio.FIRST_COMPLETED)
            summary.cancel()
            if lost.done():
                return lost.result()
            if not args.stay:
                break
            ended.clear()  # a replay that loops: the next summary
            view.summary_seen = False
    finally:
        lost.cancel()
    # The run is over: its last messages (the ends, after the summary) arrive once the others
    # have left; then the clients get a moment to take the channels those opened.
    deadline = loop.time() + LINGER_AFTER_SUMMARY_S
    while others.alive and loop.time() < deadline:
        await asyncio.sleep(POLL_S)
    deadline = loop.time() + END_LINGER_S
    while not view.caught_up() and loop.time() < deadline:
        await asyncio.sleep(POLL_S)
    await asyncio.sleep(FLUSH_S)
    return f"the run ended; {view.messages} messages and {view.scenes} scenes served"


def body(args: argparse.Namespace, opener: process.BusOpener = process.own_bus) -> process.Body:
    """The view's life as a node (its own process, or a composed run's); ConfigError (one line)
    if its server cannot start."""

    async def life() -> int:
        why = await serve(args, opener)
        print(f"pushwatch view: {why}", file=sys.stderr)
        return 0

    return life


def main(args: argparse.Namespace) -> int:
    failure: list[str] = []

    async def life() -> None:
        try:
            await body(args)()
        except ConfigError as err:
            failure.append(str(err))

    code = process.run(life, args.parent_pid)
    if failure:
        print(f"pushwatch view: {failure[0]}", file=sys.stderr)
        return 2
    return code
