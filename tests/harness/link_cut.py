"""A TCP proxy that can cut the link it carries: the test double for a network blip.

One process connects to the router through :class:`CuttableProxy` instead of directly. A cut
resets every connection it carries (both sides, RST: what a dropped route or a rebooted switch
looks like to TCP) and closes its listening socket, so that reconnection attempts are refused,
for as long as asked; then it listens again on the same port and relays as before.

Loopback only, and bounded: it runs in a daemon thread with its own asyncio loop, stops on
:meth:`stop` (or leaving its ``with`` block), and stops by itself after ``lifetime_s`` whatever
the test does.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import struct
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

LOOPBACK = "127.0.0.1"
CHUNK = 65536
DEFAULT_LIFETIME_S = 300.0


@dataclass
class CutRecord:
    """One cut as it happened: when (monotonic s), how long, how many connections it reset."""

    started: float
    ended: float | None = None
    reset: int = 0


@dataclass(eq=False)  # identity-hashed: it lives in a set
class _Pair:
    client: asyncio.StreamWriter
    upstream: asyncio.StreamWriter
    tasks: list[asyncio.Task[None]] = field(default_factory=list)


class CuttableProxy:
    """``127.0.0.1:port`` → ``127.0.0.1:target_port``, cut on demand (:meth:`cut`)."""

    def __init__(self, target_port: int, *, lifetime_s: float = DEFAULT_LIFETIME_S) -> None:
        self.target_port = target_port
        self.lifetime_s = lifetime_s
        self.port = 0
        self.cuts: list[CutRecord] = []
        self.accepted = 0  # connections relayed, over the proxy's life
        self.accept_times: list[float] = []  # when each was accepted (monotonic s)
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name="link-cut-proxy", daemon=True)
        self._server: asyncio.Server | None = None
        self._pairs: set[_Pair] = set()
        self._ready = threading.Event()
        self._stopped = asyncio.Event()
        self._error: BaseException | None = None

    # ---- life
    def start(self) -> CuttableProxy:
        self._thread.start()
        if not self._ready.wait(10.0):
            raise RuntimeError("the proxy did not start")
        if self._error is not None:
            raise RuntimeError(f"the proxy did not start: {self._error}")
        return self

    def stop(self) -> None:
        if self._thread.is_alive():
            with contextlib.suppress(RuntimeError):  # the loop already ended
                self._loop.call_soon_threadsafe(self._stopped.set)
            self._thread.join(10.0)

    def __enter__(self) -> CuttableProxy:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    @property
    def endpoint(self) -> str:
        """The Zenoh endpoint a process connects to instead of the router's."""
        return f"tcp/{LOOPBACK}:{self.port}"

    @property
    def connections(self) -> int:
        return len(self._pairs)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    # ---- cutting
    def cut(self, duration_s: float) -> CutRecord:
        """Reset every carried connection and refuse new ones for ``duration_s``; returns at
        once (the link comes back by itself), with the record the proxy fills in."""
        record = CutRecord(started=time.monotonic())
        future = asyncio.run_coroutine_threadsafe(self._cut(record, duration_s), self._loop)
        future.result(5.0)  # the cut has begun: connections are reset, the port is closed
        return record

    def wait_healed(self, record: CutRecord, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while record.ended is None:
            if time.monotonic() > deadline:
                raise AssertionError("the proxy did not reopen in time")
            time.sleep(0.01)

    async def _cut(self, record: CutRecord, duration_s: float) -> None:
        self.cuts.append(record)
        if self._server is not None:
            self._server.close()  # no listener: a connect is refused (RST) at once
            self._server = None
        for pair in list(self._pairs):
            record.reset += 1
            self._drop(pair)

        async def heal() -> None:
            await asyncio.sleep(duration_s)
            await self._listen()
            record.ended = time.monotonic()

        asyncio.get_running_loop().create_task(heal())

    # ---- relaying
    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._main())
        finally:
            self._loop.close()

    async def _main(self) -> None:
        try:
            await self._listen()
        except OSError as err:
            self._error = err
            self._ready.set()
            return
        self._ready.set()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._stopped.wait(), self.lifetime_s)
        if self._server is not None:
            self._server.close()
        for pair in list(self._pairs):
            self._drop(pair)
        await asyncio.sleep(0)  # the relay tasks see their cancellation

    async def _listen(self) -> None:
        self._server = await asyncio.start_server(
            self._accept, LOOPBACK, self.port, reuse_address=True
        )
        self.port = int(self._server.sockets[0].getsockname()[1])

    async def _accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            up_reader, up_writer = await asyncio.open_connection(LOOPBACK, self.target_port)
        except OSError:
            _reset(writer)
            return
        for w in (writer, up_writer):
            sock = w.get_extra_info("socket")
            if sock is not None:
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        pair = _Pair(writer, up_writer)
        self._pairs.add(pair)
        self.accepted += 1
        self.accept_times.append(time.monotonic())
        loop = asyncio.get_running_loop()
        pair.tasks = [
            loop.create_task(self._relay(reader, up_writer, pair)),
            loop.create_task(self._relay(up_reader, writer, pair)),
        ]

    async def _relay(
        self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, pair: _Pair
    ) -> None:
        try:
            while data := await reader.read(CHUNK):
                writer.write(data)
                await writer.drain()
        except (OSError, asyncio.CancelledError):
            pass
        self._drop(pair)

    def _drop(self, pair: _Pair) -> None:
        if pair not in self._pairs:
            return
        self._pairs.discard(pair)
        _reset(pair.client)
        _reset(pair.upstream)
        current = asyncio.current_task()
        for task in pair.tasks:
            if task is not current:
                task.cancel()


def _reset(writer: asyncio.StreamWriter) -> None:
    """Close with an RST, not a FIN: the peer sees "connection reset", as after a real cut."""
    sock = writer.get_extra_info("socket")
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    writer.transport.abort()


@contextlib.contextmanager
def proxied(target_endpoint: str, **kwargs: float) -> Iterator[CuttableProxy]:
    """A proxy in front of ``tcp/127.0.0.1:PORT``, stopped on exit."""
    host_port = target_endpoint.removeprefix("tcp/")
    host, _, port = host_port.rpartition(":")
    if host != LOOPBACK:
        raise ValueError(f"loopback only: {target_endpoint}")
    with CuttableProxy(int(port), **kwargs) as proxy:
        yield proxy
