"""`pushwatch replay --view`: a replay and its live view in one process, on one Zenoh session.

The view is the same node as `pushwatch view` (:mod:`pushwatch.nodes.view`), given a Bus over
the replay's own session, like a node of a composed run: the replayed messages reach it on the
publishing thread, with no router in between. Without ``--connect`` (or ``--zenoh-config``) the
session is a peer of nobody, so a recording can be watched in Foxglove with nothing else
running; with one, the replay is on that router as usual and others can listen too.

The replay waits for the view's liveliness token (and any ``--wait-for``) before it publishes,
so the view sees the world description, which comes once, at the start. With ``--loop`` the
view stays until Ctrl-C; otherwise it ends after the replay's summary, as for a run.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from collections.abc import Iterator
from contextlib import contextmanager

from bus_schemas.files import ConfigError
from bus_schemas.keys import VIEW
from pushwatch.bus import process
from pushwatch.bus.zenoh_bus import Bus, BusConfig, SharedSession, open_shared
from pushwatch.nodes import view
from pushwatch.recording.replay import Plan, plan, publish

# A replay cut before its summary (--end): the view is stopped this long after the last message.
NO_SUMMARY_GRACE_S = view.LINGER_AFTER_SUMMARY_S + view.END_LINGER_S + view.FLUSH_S


def view_arguments(args: argparse.Namespace, ready: Plan) -> argparse.Namespace:
    """The view node's arguments for this replay (as `pushwatch view` would parse them)."""
    parser = argparse.ArgumentParser(prog="pushwatch view", exit_on_error=False)
    view.add_arguments(parser)
    run_id = ready.prefix.split("/", 1)[1]
    argv = ["--run-id", run_id, "--port", str(args.view), "--host", args.view_host]
    return parser.parse_args(argv + (["--stay"] if args.loop else []))


def session_config(args: argparse.Namespace) -> BusConfig:
    if args.connect or args.zenoh_config:
        return process.bus_config(args)
    return BusConfig(mode="peer")  # nobody to connect to: the view is here


async def serve(args: argparse.Namespace, ready: Plan) -> None:
    loop = asyncio.get_running_loop()
    with open_shared(session_config(args)) as shared:
        life = view.body(view_arguments(args, ready), _opener(shared))
        watching = asyncio.ensure_future(life())
        try:
            with shared.bus(loop) as bus:
                args.wait_for = [*args.wait_for, VIEW]
                replaying = asyncio.ensure_future(
                    publish(bus, args, ready.sel, ready.origin_ns, ready.run_id)
                )
                await asyncio.wait((watching, replaying), return_when=asyncio.FIRST_COMPLETED)
                if watching.done() and not replaying.done():  # the view failed: no replay
                    replaying.cancel()
                    watching.result()
                await replaying
            await asyncio.wait_for(watching, None if args.loop else NO_SUMMARY_GRACE_S)
        except TimeoutError:
            print("pushwatch replay: the view ended with the replay (no summary)", file=sys.stderr)
        finally:
            watching.cancel()


def _opener(shared: SharedSession) -> process.BusOpener:
    @contextmanager
    def opener(_args: argparse.Namespace, loop: asyncio.AbstractEventLoop) -> Iterator[Bus]:
        with shared.bus(loop) as bus:
            yield bus

    return opener


def main(args: argparse.Namespace) -> int:
    ready = plan(args)
    if isinstance(ready, str):
        print(f"pushwatch replay: {ready}", file=sys.stderr)
        return 2
    failure: list[str] = []

    async def life() -> None:
        try:
            await serve(args, ready)
        except ConfigError as err:
            failure.append(str(err))

    code = process.run(life, args.parent_pid)
    if failure:
        print(f"pushwatch replay: {failure[0]}", file=sys.stderr)
        return 2
    return code
