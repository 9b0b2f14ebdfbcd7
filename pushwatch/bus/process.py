"""What every pushwatch process shares: common options, signals, parent watch, one TaskGroup.

A process is a thin shell: parse its options, open the bus, run one ``asyncio.TaskGroup``.
It ends cleanly on SIGINT/SIGTERM, and on its own when its launcher disappears (so a crashed
launcher never leaves orphans behind).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import gc
import os
import signal
import sys
import time
from collections.abc import Awaitable, Callable, Sequence
from contextlib import AbstractContextManager

from bus_schemas.keys import RunKeys
from pushwatch.argtypes import key_chunk
from pushwatch.bus.zenoh_bus import Bus, BusConfig, BusError, open_bus

PARENT_POLL_S = 0.5
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


class Stop(Exception):
    """Raised inside the TaskGroup to end the process normally."""


class Failed(Exception):
    """Raised inside the TaskGroup to end the process with exit code 1 and a one-line reason."""


def add_bus_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--run-id", required=True, type=key_chunk, help="key prefix pushwatch/<run-id>/"
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help=f"Zenoh endpoint of a router to join (repeatable; default {DEFAULT_ENDPOINT})",
    )
    parser.add_argument(
        "--mode",
        choices=("client", "peer", "router"),
        default="client",
        help="client: all traffic through the router (what an ACL needs); peer: direct links "
        "to the other peers, learnt through the router; router: this process is a router too, "
        "its clients connect to its --listen (`pushwatch run` makes the simulator one)",
    )
    parser.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="peer or router mode: where others reach this one (peer default tcp/127.0.0.1:0)",
    )
    parser.add_argument(
        "--zenoh-config", metavar="FILE", help="Zenoh JSON5 config (overrides --connect)"
    )
    parser.add_argument(
        "--faults", metavar="PLAN", help="fault plan applied to what this process receives"
    )
    parser.add_argument("--fault-seed", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument(
        "--fault-clock",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help=argparse.SUPPRESS,
    )
    parser.add_argument("--parent-pid", type=int, help=argparse.SUPPRESS)
    parser.add_argument(
        "--connect-timeout-s",
        type=positive_seconds,
        metavar="S",
        help="at start, wait this long for the router (a client otherwise fails at once when "
        "it is not up yet; the systemd units wait for it this way)",
    )


def positive_seconds(text: str) -> float:
    """An option's duration in seconds: finite and > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 < value < 1e9:
        raise argparse.ArgumentTypeError("must be > 0 s and finite")
    return value


class LinkNotice:
    """One line on stderr when this process loses its link to the router, and one when it is
    back (with how long it was down). Zenoh reconnects by itself; the process goes on meanwhile.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self.down_since: float | None = None
        self.quiet = False  # set when the run is over: a link that goes then is no news

    def __call__(self, up: bool) -> None:
        if self.quiet:
            return
        now = time.monotonic()
        if not up and self.down_since is None:
            self.down_since = now
            print(f"pushwatch {self.name}: link to the router lost; reconnecting", file=sys.stderr)
        elif up and self.down_since is not None:
            down_s, self.down_since = now - self.down_since, None
            print(
                f"pushwatch {self.name}: link to the router back after {down_s:.2f} s",
                file=sys.stderr,
            )


# How a node opens its bus: a session of its own (a process of its own, the default), or a Bus
# over a session it shares with the other nodes of one process (the composed placement).
BusOpener = Callable[[argparse.Namespace, asyncio.AbstractEventLoop], AbstractContextManager[Bus]]
# A node's whole life, once its configuration is read; it may end with an exit code.
Body = Callable[[], Awaitable[int | None]]


def own_bus(
    args: argparse.Namespace, loop: asyncio.AbstractEventLoop
) -> AbstractContextManager[Bus]:
    """A session of the node's own, as its command line says."""
    return open_bus(bus_config(args), loop)


def bus_config(args: argparse.Namespace) -> BusConfig:
    listen = tuple(args.listen or (["tcp/127.0.0.1:0"] if args.mode == "peer" else []))
    extra: dict[str, object] = {}
    timeout_s = getattr(args, "connect_timeout_s", None)
    if timeout_s is not None:  # keep trying a router that is not up yet, this long
        extra["connect/timeout_ms"] = int(timeout_s * 1000)
    return BusConfig(
        mode=args.mode,
        # A --zenoh-config file names its own endpoints; the default only stands in without one.
        connect=tuple(args.connect or ([] if args.zenoh_config else [DEFAULT_ENDPOINT])),
        listen=listen,
        config_file=args.zenoh_config,
        extra=extra,
    )


async def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        await asyncio.sleep(PARENT_POLL_S)
    raise Stop("launcher is gone")


async def _wait_for_signal() -> None:
    loop = asyncio.get_running_loop()
    stopped = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stopped.set)
    await stopped.wait()
    raise Stop("signal")


async def _supervise(body: Body, parent_pid: int | None) -> None:
    async def run_body() -> None:
        await body()
        raise Stop("done")

    try:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(run_body())
            tg.create_task(_wait_for_signal())
            if parent_pid is not None:
                tg.create_task(_watch_parent(parent_pid))
    except* Stop:
        pass


def run(body: Body, parent_pid: int | None = None) -> int:
    """Run ``body`` until it returns, a signal arrives or the parent dies. Returns an exit code."""
    # Everything imported so far lives for the whole process: freeze it out of the collector,
    # so a full collection in the middle of a tick does not walk zenoh's, pymunk's and numpy's
    # objects (measured ~5 ms on this machine).
    if parent_pid is not None and os.getppid() != parent_pid:
        # A launcher's child command run again by hand, after that launcher (and its run) ended:
        # it would wait for a router that is gone (a minute) and then fail. Say so at once.
        print(
            f"pushwatch: --parent-pid {parent_pid} is not this process's parent: the launcher "
            "that started this command has ended, and its run with it (to join a run by hand, "
            "leave out --parent-pid)",
            file=sys.stderr,
        )
        return 2
    gc.collect()
    gc.freeze()
    code = 0
    try:
        _profiled(lambda: asyncio.run(_supervise(body, parent_pid)))
    except* BusError as bus_errors:
        _print_all(bus_errors)
        code = 2
    except* Failed as failures:
        _print_all(failures)
        code = 1
    except* KeyboardInterrupt:
        code = 130
    return code


def _profiled(call: Callable[[], None]) -> None:
    """With PUSHWATCH_PROFILE=DIR set, write a cProfile of this process to DIR (for developers)."""
    folder = os.environ.get("PUSHWATCH_PROFILE")
    if not folder:
        call()
        return
    import cProfile

    profile = cProfile.Profile()
    try:
        profile.runcall(call)
    finally:
        name = "-".join(a for a in sys.argv[1:3] if not a.startswith("-")).replace("/", "_")
        profile.dump_stats(os.path.join(folder, f"{name or 'process'}-{os.getpid()}.prof"))


def install_faults(
    bus: Bus,
    args: argparse.Namespace,
    receiver: str,
    keys: RunKeys,
    on_withheld: Callable[[], None] | None = None,
    *,
    team: Sequence[str],
    decides_from_previous_tick: bool = False,
) -> None:
    """With --faults, every message this process receives passes the plan's decisions first.

    ``on_withheld()`` runs after a message is withheld: a receiver waiting on it can go on.
    ``team`` are the robots of the run (a partition or a freeze cuts a process off from every
    other); ``decides_from_previous_tick``: the receiver (a pusher) acts at tick k on what its
    peers said at k - 1, so a delay of d ticks is released one tick later (PUSHER_CONSUME_LAG).
    """
    if not getattr(args, "faults", None):
        return
    from pushwatch.bus.faulting import FaultFilter
    from pushwatch.bus.outbox import Outbox
    from pushwatch.faults.engine import FaultEngine
    from pushwatch.faults.inbox import PUSHER_CONSUME_LAG, FaultInbox
    from pushwatch.faults.plan import NOT_AGENTS, load

    processes = (*NOT_AGENTS, *team)
    engine = FaultEngine(load(args.faults), args.fault_seed, receiver, processes=processes)
    if not engine.active:
        return
    lag = PUSHER_CONSUME_LAG if decides_from_previous_tick else None
    inbox: FaultInbox[tuple[Callable[[str, bytes], None], bytes]] = FaultInbox(
        engine, prefix=keys.prefix + "/", clock=args.fault_clock, consume_lag=lag
    )
    out = Outbox(bus, receiver)
    key = keys.faults(receiver)

    def emit(kind: str, tick: int, stamp_ns: int, detail: str) -> None:
        out.event(key, tick, stamp_ns, kind, detail)

    bus.faults = FaultFilter(inbox, emit, bus.loop, keys.prefix + "/")
    if on_withheld is not None:
        bus.faults.on_withheld(on_withheld)


def flush_faults(bus: Bus) -> None:
    """A node is done: the fault events still waiting for their tick to settle leave now."""
    if bus.faults is not None:
        bus.faults.flush()


def _print_all(group: BaseExceptionGroup[BaseException]) -> None:
    for err in group.exceptions:
        print(f"pushwatch: {err}", file=sys.stderr)


def ignore_broken_pipe() -> contextlib.AbstractContextManager[None]:
    return contextlib.suppress(BrokenPipeError)
