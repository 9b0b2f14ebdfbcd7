"""The only module of pushwatch that imports zenoh.

Everything else talks to :class:`Bus`: bytes in, bytes out, keys as strings. Zenoh callbacks run
on Zenoh's threads; they only hand the data to the asyncio loop (through :class:`LoopInbox`) and
never block, never call back into Zenoh.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Literal, Protocol, cast

import zenoh

from pushwatch.bus.faulting import FaultFilter

Handler = Callable[[str, bytes], None]
LivelinessHandler = Callable[[str, bool], None]
LinkHandler = Callable[[bool], None]
Mode = Literal["client", "peer", "router"]

zenoh.init_log_from_env_or("error")


class BusError(Exception):
    """The bus could not be opened or used; the message is one line for the user."""


@dataclass(frozen=True)
class BusConfig:
    """How a process joins the bus. ``config_file`` (Zenoh JSON5) wins over the other fields."""

    mode: Mode = "client"
    connect: Sequence[str] = ()
    listen: Sequence[str] = ()
    config_file: str | None = None
    multicast_scouting: bool = False
    extra: dict[str, object] = field(default_factory=dict)  # Zenoh config path -> JSON value


# How a process that lost its router link gets it back. Zenoh's client reconnects by itself, for
# ever (its runtime restarts the client's connect loop when the session to the router closes),
# sleeping `connect/retry` between attempts; the default (1 s, doubling up to 4 s) left a 3 s
# blip unhealed for up to 7 s. 50 ms doubling up to 200 ms: back within 0.2 s of the link,
# for the price of five refused TCP connects a second while it is down. The same retry paces a
# first connect that waits (`connect/timeout_ms`, --connect-timeout-s) and a router's links to
# the routers it connects to. A config file that sets `connect/retry` keeps its own.
RECONNECT_RETRY = {"period_init_ms": 50, "period_max_ms": 200, "period_increase_factor": 2}


# Zenoh's shared memory, off. By default (1.10: `transport/shared_memory`, enabled, "lazy",
# `transport_optimization` for messages >= 3072 bytes) the first put of 3 KB or more makes the
# publishing process create a 16 MiB pool in /dev/shm, and every process on the host that
# receives from it maps it whole, plus a 1.25 MiB segment of Zenoh's own: measured, +19 MB of
# RSS in every process of a run at the moment the watcher's perception first grew past 3 KB
# (+35 MB in the two routers, which map two pools), and a few MB of private memory besides.
# Our messages are a few KB (the largest, the perception, ~3 KB): a copy over loopback costs
# nothing worth 16 MiB a publisher. `benchmarks/bench_soak.py` shows the jump with it on.
# A config file decides for itself (Zenoh's default is on; each shipped deploy/*.json5: off).
SHARED_MEMORY = False


def _zenoh_config(cfg: BusConfig) -> zenoh.Config:
    settings: dict[str, object] = {}
    if cfg.config_file:
        try:
            conf = zenoh.Config.from_file(cfg.config_file)
        except Exception as err:  # zenoh raises ZError or OSError variants
            raise BusError(f"{cfg.config_file}: not a usable Zenoh config: {err}") from None
        if json.loads(conf.get_json("connect/retry")) is None:
            settings["connect/retry"] = RECONNECT_RETRY
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(cfg.mode))
        settings["connect/retry"] = RECONNECT_RETRY
        settings["transport/shared_memory/enabled"] = SHARED_MEMORY
    settings["scouting/multicast/enabled"] = cfg.multicast_scouting
    if cfg.mode == "router" and not cfg.multicast_scouting:
        # A router waits scouting/delay (500 ms by default) for scouting before open returns;
        # with multicast off there is nothing to wait for: 0.5 s -> 2 ms per router opened.
        settings["scouting/delay"] = 0
    if cfg.connect:
        settings["connect/endpoints"] = list(cfg.connect)
    if cfg.listen:
        settings["listen/endpoints"] = list(cfg.listen)
    settings.update(cfg.extra)
    for path, value in settings.items():
        try:
            conf.insert_json5(path, json.dumps(value))
        except Exception as err:
            raise BusError(f"bad Zenoh setting {path}={value!r}: {err}") from None
    return conf


Sink = Callable[[list[tuple[str, bytes]]], None]
Batch = list[tuple[str, bytes]]

# subscribe_bulk: Zenoh queues at most BULK_CAPACITY samples for the subscription's thread (its
# receive thread blocks when the queue is full: back-pressure to the sender, never a drop); the
# thread hands them to the sink in batches of at most BULK_BATCH (small enough to stay in cache).
BULK_CAPACITY = 8192
BULK_BATCH = 512
BULK_NAP_S = 0.001
# A bulk subscription declares each new key it receives (up to this many): see _pump.
BULK_DECLARED_KEYS = 4096
# On close, bulk subscriptions end first and samples already on their way get this long to
# arrive while the keys they name are still declared (else Zenoh logs an error for each).
BULK_CLOSE_DRAIN_S = 0.1
BULK_STOP_WAIT_S = 0.2
DRAINED_POLL_S = 0.002


class LoopInbox:
    """Hands items from Zenoh threads to the asyncio loop in batches.

    One ``call_soon_threadsafe`` per burst, not per message: a tick's messages arrive together
    (Zenoh batches them on the wire), and waking the loop once per message would cost more than
    the work. Items keep their arrival order across all subscriptions that share the inbox.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._items: deque[tuple[Sink, str, bytes]] = deque()
        self._lock = threading.Lock()
        self._scheduled = False
        self._held = False  # a frozen node's inbox keeps what arrives until it is released
        self._closed = False  # a closed (killed) node's inbox hands on nothing more
        # The loop's thread: Zenoh delivers a put to a subscriber of the same session on the
        # putting thread, so in one process (composed placement) most puts come from here.
        self._loop_thread = threading.get_ident()

    def put(self, sink: Sink, key: str, payload: bytes) -> None:  # any thread
        with self._lock:
            if self._closed:
                return
            self._items.append((sink, key, payload))
            if self._scheduled or self._held:
                return
            self._scheduled = True
        if threading.get_ident() == self._loop_thread:
            self._loop.call_soon(self._drain)  # no wake-up needed: the loop is running this
            return
        # RuntimeError: the loop is closed, the process is shutting down.
        with contextlib.suppress(RuntimeError):
            self._loop.call_soon_threadsafe(self._drain)

    def close(self) -> None:
        """Hand on nothing more: what is waiting and whatever still arrives is dropped."""
        with self._lock:
            self._closed = True
            self._items.clear()

    def hold(self) -> None:
        """Keep what arrives from now on (a frozen node hears nothing until released)."""
        with self._lock:
            self._held = True

    def release(self) -> None:
        """Hand on what was kept, in arrival order, and everything after it as usual."""
        with self._lock:
            self._held = False
            if self._scheduled or not self._items:
                return
            self._scheduled = True
        self._loop.call_soon_threadsafe(self._drain)

    def _drain(self) -> None:  # loop thread
        with self._lock:
            if self._closed:
                return
            items = list(self._items)
            self._items.clear()
            self._scheduled = False
        # Consecutive items for the same sink go to it as one batch.
        start = 0
        for i in range(1, len(items) + 1):
            if i == len(items) or items[i][0] != items[start][0]:
                _deliver(items[start][0], [(key, payload) for _, key, payload in items[start:i]])
                start = i


def _deliver(sink: Sink, batch: list[tuple[str, bytes]]) -> None:
    """One sink's failure must not cost the other sinks their messages: report, go on."""
    try:
        sink(batch)
    except Exception as err:  # a bug in a handler, or input it did not expect
        print(f"pushwatch: a message handler failed: {type(err).__name__}: {err}", file=sys.stderr)


def _pump(
    sub: zenoh.Subscriber[zenoh.handlers.Handler[zenoh.Sample]],
    sink: Sink,
    declare: Callable[[str], None],
    stop: threading.Event,
    on_idle: Callable[[], None] | None = None,
) -> None:
    """A bulk subscription's thread: wait for a sample, take all that are queued, hand them to
    ``sink`` (on this thread: the batch is written while its bytes are still in the cache).

    When the queue runs empty it naps for ``BULK_NAP_S`` and looks once more before it blocks:
    under load samples keep coming, and a pump that blocks on an empty queue costs Zenoh's
    receive thread a wake-up (a futex call) for nearly every sample.

    Each key seen for the first time is declared to the session (``declare_keyexpr``). The
    router then sends that key as the numeric id this session gave it, which the session
    resolves to its cached route at once; a key sent as a string is matched against every
    subscription again for each sample, which on the receive thread cost more than all the
    rest of receiving a sample (measured: ~3 µs of its ~4 µs at 200k messages/s).

    Ends when the session is closed (Zenoh then raises, after the last queued sample), or at
    ``stop``: then it undeclares the subscription itself (Zenoh does not let another thread do
    that while this one uses it).
    """
    recv, try_recv = sub.recv, sub.try_recv
    sample: zenoh.Sample | None = None
    batch: Batch = []
    declared: set[str] = set()
    try:
        while not stop.is_set():
            if sample is None:
                sample = recv()  # waits without the GIL
            append = batch.append
            while sample is not None and len(batch) < BULK_BATCH:
                append((str(sample.key_expr), sample.payload.to_bytes()))
                sample = try_recv()
            if len(declared) < BULK_DECLARED_KEYS:
                for key, _ in batch:
                    if key not in declared:
                        declared.add(key)
                        declare(key)
            _deliver(sink, batch)
            batch = []
            if sample is None:
                if on_idle is not None:
                    on_idle()
                time.sleep(BULK_NAP_S)
                sample = try_recv()
    except zenoh.ZError:
        if batch:
            _deliver(sink, batch)
        return
    with contextlib.suppress(zenoh.ZError):
        sub.undeclare()  # type: ignore[no-untyped-call]


class Bus:
    """A Zenoh session seen from asyncio by one node. Create with :func:`open_bus` (a session of
    its own) or :meth:`SharedSession.bus` (one of several nodes on one session)."""

    def __init__(
        self, session: zenoh.Session, loop: asyncio.AbstractEventLoop, *, owns_session: bool = True
    ) -> None:
        self._session = session
        self._owns_session = owns_session  # False: the session outlives this node's bus
        self._loop = loop
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._keep: list[object] = []  # declared entities live as long as the bus
        self._pumps: list[threading.Thread] = []
        self._pump_idle: list[threading.Event] = []  # set by each pump when its queue is empty
        self._stop_pumps = threading.Event()
        self._inbox = LoopInbox(loop)  # one per session: a burst wakes the loop once
        self.faults: FaultFilter | None = None  # fault injection on receive (a fault plan)
        self._closed = False

    @property
    def loop(self) -> asyncio.AbstractEventLoop:
        return self._loop

    def put(self, key: str, payload: bytes) -> None:
        if self._closed:
            return
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK
            )
            self._publishers[key] = pub
        pub.put(payload)

    def subscribe(self, key_expr: str, handler: Handler) -> None:
        """``handler(key, payload)`` runs on the event loop, in arrival order."""

        def deliver(batch: list[tuple[str, bytes]]) -> None:
            faults = self.faults
            for key, payload in batch:
                if faults is None:
                    handler(key, payload)
                else:
                    faults.deliver(handler, key, payload)

        self.subscribe_batches(key_expr, deliver)

    def subscribe_batches(self, key_expr: str, sink: Sink) -> None:
        """``sink(batch)`` on the event loop with every burst of samples, in arrival order.

        The callback runs on Zenoh's own receive thread (``indirect=False``): it only appends
        under a lock and never blocks, and it saves a thread hand-off per message — what a
        control loop needs.
        """
        inbox = self._inbox

        def on_sample(sample: zenoh.Sample) -> None:  # Zenoh thread: hand over, nothing else
            inbox.put(sink, str(sample.key_expr), sample.payload.to_bytes())

        handler = zenoh.handlers.Callback(on_sample, indirect=False)
        self._keep.append(self._session.declare_subscriber(key_expr, handler))

    async def settle(self, linger_s: float) -> None:
        """Before a node ends: give what it put ``linger_s`` to reach remote subscribers, if
        its session closes with it. A session shared with other nodes stays open (and carries
        the node's last messages on): then there is nothing to wait for."""
        if self._owns_session:
            await asyncio.sleep(linger_s)

    def hold(self) -> None:
        """A frozen node: what arrives for it is kept, and it acts on nothing, until
        :meth:`release` (as a SIGSTOPped process's socket keeps what arrives)."""
        self._inbox.hold()

    def release(self) -> None:
        self._inbox.release()

    def close(self) -> None:
        """Undeclare everything this bus declared — its liveliness token vanishes for everyone,
        its subscriptions end — and leave the session open (others may share it).

        From the first line on, the node is as silent as a killed process: nothing more reaches
        its handlers (not even its own token vanishing) and nothing it puts leaves."""
        self._closed = True
        self._inbox.close()
        if self._owns_session:
            self._end_bulk()
        else:
            # A pump waiting on a quiet subscription cannot be woken from here; it ends when the
            # shared session closes. Its sink refuses what still comes (the node is finished).
            self._stop_pumps.set()
        for entity in reversed(self._keep):
            # RuntimeError: a bulk subscription its pump is still waiting on (see above).
            with contextlib.suppress(zenoh.ZError, RuntimeError):
                if isinstance(entity, zenoh.KeyExpr):
                    self._session.undeclare(entity)
                else:
                    cast(_Undeclarable, entity).undeclare()
        self._keep.clear()
        for pub in self._publishers.values():
            with contextlib.suppress(zenoh.ZError):
                pub.undeclare()  # type: ignore[no-untyped-call]
        self._publishers.clear()

    def subscribe_bulk(self, key_expr: str, sink: Sink) -> None:
        """``sink(batch)`` with every burst of samples, in arrival order, on a thread of its own
        (not the event loop: ``sink`` must do its own locking). For a recorder at hundreds of
        thousands of messages per second.

        On a session shared with other nodes (composed) the samples come from the loop's own
        thread, put by the other nodes: the sink then runs on the loop too, in bursts through
        the inbox. A thread of its own there only fought the nodes for the GIL (measured: the
        run stepped at an RTF of 40 with it, 95 without recording).

        Zenoh queues the samples in a bounded FIFO; a full queue blocks its receive thread, so
        a slow sink slows the sender (congestion control BLOCK) and nothing is dropped. The
        subscription's thread drains the queue in bursts, holding the GIL for a whole burst
        instead of taking it once per sample as a Python callback does. It ends when the bus
        is closed. :meth:`drained` says when what has reached the session is in the sink.
        """
        if not self._owns_session:
            self.subscribe_batches(key_expr, sink)
            return
        sub = self._session.declare_subscriber(key_expr, zenoh.handlers.FifoChannel(BULK_CAPACITY))
        self._keep.append(sub)
        idle = threading.Event()
        self._pump_idle.append(idle)
        pump = threading.Thread(
            target=_pump,
            args=(sub, sink, self._declare_key, self._stop_pumps, idle.set),
            name="pushwatch-bulk",
            daemon=True,
        )
        self._pumps.append(pump)
        pump.start()

    async def drained(self, timeout_s: float) -> None:
        """Until what reached the session so far is in the bulk sinks (at most ``timeout_s``):
        each pump has found its queue empty since the call; on the loop, the pending drains
        have run."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        for idle in self._pump_idle:
            idle.clear()
        await asyncio.sleep(0)  # drains already scheduled on the loop run first
        while not all(idle.is_set() for idle in self._pump_idle) and loop.time() < deadline:
            await asyncio.sleep(DRAINED_POLL_S)

    def _end_bulk(self) -> None:
        """Before the session closes: bulk subscriptions end and what is in flight lands.

        Closing the session undeclares the keys the pumps declared; samples still on their way
        would then name unknown keys (Zenoh logs an error for each). A pump that is busy sees
        ``stop`` within a burst and undeclares its subscription; one waiting on a quiet bus
        stays put, and with no traffic there is nothing in flight.
        """
        if not self._pumps:
            return
        self._stop_pumps.set()
        for pump in self._pumps:
            pump.join(BULK_STOP_WAIT_S)
        if any(not pump.is_alive() for pump in self._pumps):
            time.sleep(BULK_CLOSE_DRAIN_S)

    def _declare_key(self, key: str) -> None:
        """Declare ``key`` to Zenoh for the life of the bus (see :func:`_pump`); never fails."""
        with contextlib.suppress(
            zenoh.ZError
        ):  # a closing session, or a key it will not declare: no matter
            self._keep.append(self._session.declare_keyexpr(key))

    def declare_alive(self, key: str) -> None:
        """A liveliness token: it vanishes for everyone when this process dies, however it dies."""
        self._keep.append(self._session.liveliness().declare_token(key))

    def router_count(self) -> int:
        """Routers this session is linked to now (0 while its link to the router is down)."""
        return len(list(self._session.info.routers_zid()))

    async def query_alive(self, key_expr: str, timeout_s: float = 1.0) -> set[str]:
        """The keys of the liveliness tokens present now (a query, in a worker thread)."""

        def collect() -> set[str]:
            replies = self._session.liveliness().get(key_expr, timeout=timeout_s)
            return {str(r.ok.key_expr) for r in replies if r.ok is not None}

        return await asyncio.to_thread(collect)

    def watch_alive(self, key_expr: str, handler: LivelinessHandler) -> None:
        """``handler(key, alive)`` on the loop for each token appearing (True) or vanishing.

        Through the same inbox as the messages: a token that vanished before a message arrived
        is seen before that message. Lockstep agents rely on it (a partner's death, seen before
        the simulator's next tick, is what lets them stop waiting for it deterministically).
        """
        inbox = self._inbox

        def deliver(batch: list[tuple[str, bytes]]) -> None:
            for key, flag in batch:
                handler(key, flag == _ALIVE)

        def on_change(sample: zenoh.Sample) -> None:  # Zenoh thread: hand over, nothing else
            alive = sample.kind == zenoh.SampleKind.PUT
            inbox.put(deliver, str(sample.key_expr), _ALIVE if alive else _GONE)

        self._keep.append(
            self._session.liveliness().declare_subscriber(key_expr, on_change, history=True)
        )

    def watch_link(self, handler: LinkHandler) -> None:
        """``handler(up)`` on the loop whenever this process's link to the Zenoh routers changes:
        False when its last transport to a router closed, True when one is open again (and once
        at the start, for the link it opened with).

        Through the same inbox as messages and liveliness: when the link is reported back, the
        tokens and messages that arrived before it were delivered first. Zenoh reconnects by
        itself (see RECONNECT_RETRY); this only tells the process. A router that connects to no
        other router (the hub) has no such link and never reports.
        """
        inbox = self._inbox
        routers: set[str] = set()
        lock = threading.Lock()

        def deliver(batch: list[tuple[str, bytes]]) -> None:
            for _key, flag in batch:
                handler(flag == _ALIVE)

        def on_event(event: zenoh.TransportEvent) -> None:  # Zenoh thread: hand over only
            transport = event.transport
            if transport.whatami != zenoh.WhatAmI.ROUTER:
                return
            with lock:
                before = bool(routers)
                if event.kind == zenoh.SampleKind.PUT:
                    routers.add(str(transport.zid))
                else:
                    routers.discard(str(transport.zid))
                after = bool(routers)
            if before != after:
                inbox.put(deliver, "link", _ALIVE if after else _GONE)

        self._keep.append(
            self._session.info.declare_transport_events_listener(
                zenoh.handlers.Callback(on_event, indirect=False), history=True
            )
        )


_ALIVE, _GONE = b"1", b"0"


class _Undeclarable(Protocol):
    def undeclare(self) -> None: ...


@contextmanager
def open_bus(cfg: BusConfig, loop: asyncio.AbstractEventLoop) -> Iterator[Bus]:
    """Open a session; it is closed on exit, which also ends Zenoh's callback threads."""
    conf = _zenoh_config(cfg)
    try:
        session = zenoh.open(conf)
    except Exception as err:
        where = ", ".join(cfg.connect) or ", ".join(cfg.listen) or cfg.config_file or "the bus"
        raise BusError(f"cannot open Zenoh session ({cfg.mode}) on {where}: {err}") from None
    bus = Bus(session, loop)
    try:
        yield bus
    finally:
        bus._end_bulk()
        session.close()  # type: ignore[no-untyped-call]


class SharedSession:
    """One Zenoh session for several nodes of one process (the composed placement).

    Each node gets a :class:`Bus` of its own over it — its own subscriptions, liveliness token,
    fault layer and inbox — so nothing in a node depends on where it is placed; a put reaches a
    subscriber of the same session in microseconds, on the putting thread, with no socket and
    no thread hand-off. Closing one node's bus undeclares what it declared (its token vanishes:
    a kill, as its peers see it); the session stays up for the others.
    """

    def __init__(self, session: zenoh.Session) -> None:
        self._session = session

    @contextmanager
    def bus(self, loop: asyncio.AbstractEventLoop) -> Iterator[Bus]:
        bus = Bus(self._session, loop, owns_session=False)
        try:
            yield bus
        finally:
            bus.close()


@contextmanager
def open_shared(cfg: BusConfig) -> Iterator[SharedSession]:
    """A session to share among the nodes of this process; closed on exit."""
    try:
        session = zenoh.open(_zenoh_config(cfg))
    except Exception as err:
        where = ", ".join(cfg.listen) or ", ".join(cfg.connect) or "the bus"
        raise BusError(f"cannot open Zenoh session ({cfg.mode}) on {where}: {err}") from None
    try:
        yield SharedSession(session)
    finally:
        session.close()  # type: ignore[no-untyped-call]


@contextmanager
def open_router(listen: Sequence[str], *, config_file: str | None = None) -> Iterator[None]:
    """Zenoh's router, in this process: what `zenohd` would be, for machines without it."""
    conf = _zenoh_config(BusConfig(mode="router", listen=listen, config_file=config_file))
    try:
        session = zenoh.open(conf)
    except Exception as err:
        raise BusError(f"cannot start the Zenoh router on {', '.join(listen)}: {err}") from None
    try:
        yield
    finally:
        session.close()  # type: ignore[no-untyped-call]
