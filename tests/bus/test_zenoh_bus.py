"""The Zenoh bridge: data reaches the event loop in order, liveliness shows arrivals and departures."""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time

import pytest

from pushwatch.bus.zenoh_bus import Bus, BusConfig, BusError, LoopInbox, open_bus


async def _until(predicate: object, timeout_s: float = 5.0) -> None:
    deadline = asyncio.get_running_loop().time() + timeout_s
    while not predicate():  # type: ignore[operator]
        if asyncio.get_running_loop().time() > deadline:
            raise AssertionError("condition not met in time")
        await asyncio.sleep(0.005)


def test_pub_sub_through_the_router_keeps_order_and_bytes(router: str, run_id: str) -> None:
    async def body() -> list[tuple[str, bytes]]:
        loop = asyncio.get_running_loop()
        got: list[tuple[str, bytes]] = []
        cfg = BusConfig(connect=(router,))
        with open_bus(cfg, loop) as a, open_bus(cfg, loop) as b:
            b.subscribe(f"pushwatch/{run_id}/**", lambda k, p: got.append((k, p)))
            b.declare_alive(f"pushwatch/{run_id}/alive/b")
            seen: list[tuple[str, bool]] = []
            a.watch_alive(f"pushwatch/{run_id}/alive/*", lambda k, al: seen.append((k, al)))
            await _until(lambda: seen)
            for i in range(2000):
                a.put(f"pushwatch/{run_id}/x", i.to_bytes(4, "big"))
            await _until(lambda: len(got) == 2000)
        return got

    got = asyncio.run(body())
    assert [int.from_bytes(p, "big") for _, p in got] == list(range(2000))
    assert {k for k, _ in got} == {f"pushwatch/{run_id}/x"}


def test_bulk_subscription_loses_nothing_when_its_consumer_is_slow(
    router: str, run_id: str
) -> None:
    """The recorder's path: a slow sink back-pressures the sender; every sample arrives, in
    order per key, with its exact bytes; the pump thread ends with the session."""
    keys = [f"pushwatch/{run_id}/k{i}" for i in range(3)]
    count = 30_000

    async def body() -> list[tuple[str, bytes]]:
        loop = asyncio.get_running_loop()
        got: list[tuple[str, bytes]] = []

        def slow_sink(batch: list[tuple[str, bytes]]) -> None:
            got.extend(batch)
            time.sleep(0.002)  # Zenoh's queue fills and its receive thread waits

        cfg = BusConfig(connect=(router,))
        with open_bus(cfg, loop) as a, open_bus(cfg, loop) as b:
            b.subscribe_bulk(f"pushwatch/{run_id}/**", slow_sink)
            await asyncio.sleep(0.3)
            for i in range(count):
                a.put(keys[i % 3], i.to_bytes(4, "big") * 40)
                if i % 2000 == 0:
                    await asyncio.sleep(0)  # let the loop deliver while we send
            await _until(lambda: len(got) == count, timeout_s=30)
        return got

    before = {t.ident for t in threading.enumerate()}
    got = asyncio.run(body())
    for key in keys:
        seqs = [int.from_bytes(p[:4], "big") for k, p in got if k == key]
        assert seqs == list(range(keys.index(key), count, 3))
    assert all(p == p[:4] * 40 for _, p in got)
    deadline = time.monotonic() + 5
    while any(t.name == "pushwatch-bulk" and t.ident not in before for t in threading.enumerate()):
        assert time.monotonic() < deadline, "the pump thread outlived its session"
        time.sleep(0.01)


def test_liveliness_reports_a_process_leaving(router: str, run_id: str) -> None:
    async def body() -> list[tuple[str, bool]]:
        loop = asyncio.get_running_loop()
        seen: list[tuple[str, bool]] = []
        cfg = BusConfig(connect=(router,))
        with open_bus(cfg, loop) as watcher:
            watcher.watch_alive(f"pushwatch/{run_id}/alive/*", lambda k, al: seen.append((k, al)))
            with open_bus(cfg, loop) as leaving:
                leaving.declare_alive(f"pushwatch/{run_id}/alive/agent")
                await _until(lambda: seen)
            await _until(lambda: len(seen) == 2)
        return seen

    key = f"pushwatch/{run_id}/alive/agent"
    assert asyncio.run(body()) == [(key, True), (key, False)]


def test_unreachable_router_is_one_clear_error(endpoint: str) -> None:
    async def body() -> None:
        with open_bus(BusConfig(connect=(endpoint,)), asyncio.get_running_loop()):
            pass

    with pytest.raises(BusError, match="cannot open Zenoh session"):
        asyncio.run(body())


def test_loop_inbox_batches_items_from_other_threads_in_order() -> None:
    async def body() -> list[list[tuple[str, bytes]]]:
        loop = asyncio.get_running_loop()
        batches: list[list[tuple[str, bytes]]] = []
        inbox = LoopInbox(loop)

        def produce() -> None:
            for i in range(5000):
                inbox.put(batches.append, "k", str(i).encode())

        thread = threading.Thread(target=produce)
        thread.start()
        thread.join()
        await _until(lambda: sum(len(b) for b in batches) == 5000)
        return batches

    batches = asyncio.run(body())
    flat = [int(p) for batch in batches for _, p in batch]
    assert flat == list(range(5000))
    assert len(batches) < 5000  # handed over in bursts, not one wake-up per item


def test_a_router_process_serves_clients_that_start_before_it(endpoint: str, run_id: str) -> None:
    """What `pushwatch run` does with the simulator: a router that is also a participant,
    its clients started first and told to keep trying."""
    key = f"pushwatch/{run_id}/x"

    async def body() -> tuple[list[bytes], list[bytes]]:
        loop = asyncio.get_running_loop()
        at_client: list[bytes] = []
        at_router: list[bytes] = []
        with contextlib.ExitStack() as stack:
            routers: list[Bus] = []

            def open_router_later() -> None:
                time.sleep(0.5)  # the client is already trying to connect
                cfg = BusConfig(mode="router", listen=(endpoint,))
                routers.append(stack.enter_context(open_bus(cfg, loop)))

            thread = threading.Thread(target=open_router_later)
            thread.start()
            client_cfg = BusConfig(connect=(endpoint,), extra={"connect/timeout_ms": 10_000})
            client = stack.enter_context(open_bus(client_cfg, loop))  # waits for the router
            thread.join()
            client.subscribe(key + "/down", lambda _k, p: at_client.append(p))
            routers[0].subscribe(key + "/up", lambda _k, p: at_router.append(p))
            await asyncio.sleep(0.5)  # declarations propagate
            client.put(key + "/up", b"cmd")
            routers[0].put(key + "/down", b"tick")
            await _until(lambda: bool(at_client and at_router))
        return at_client, at_router

    assert asyncio.run(body()) == ([b"tick"], [b"cmd"])


def test_query_alive_lists_the_tokens_present_now(router: str, run_id: str) -> None:
    async def body() -> set[str]:
        loop = asyncio.get_running_loop()
        cfg = BusConfig(connect=(router,))
        with open_bus(cfg, loop) as a, open_bus(cfg, loop) as b:
            a.declare_alive(f"pushwatch/{run_id}/alive/a")
            b.declare_alive(f"pushwatch/{run_id}/alive/b")
            await asyncio.sleep(0.3)
            return await a.query_alive(f"pushwatch/{run_id}/alive/*")

    assert asyncio.run(body()) == {f"pushwatch/{run_id}/alive/a", f"pushwatch/{run_id}/alive/b"}


def test_nodes_sharing_a_session_talk_and_a_closed_one_is_as_silent_as_a_killed_one(
    run_id: str,
) -> None:
    """The composed placement: each node a Bus over one session. Closing one (a kill) takes
    its token away for the others, and from then on it neither hears nor says anything."""
    from pushwatch.bus.zenoh_bus import open_shared

    key = f"pushwatch/{run_id}/x"

    async def body() -> tuple[list[bytes], list[bytes], list[tuple[str, bool]]]:
        loop = asyncio.get_running_loop()
        heard_by_a: list[bytes] = []
        heard_by_b: list[bytes] = []
        seen: list[tuple[str, bool]] = []
        with (
            open_shared(BusConfig(mode="peer")) as shared,
            shared.bus(loop) as b,
            shared.bus(loop) as a,
        ):
            a.subscribe(key, lambda _k, p: heard_by_a.append(p))
            b.subscribe(key, lambda _k, p: heard_by_b.append(p))
            b.watch_alive(f"pushwatch/{run_id}/alive/*", lambda k, al: seen.append((k, al)))
            a.declare_alive(f"pushwatch/{run_id}/alive/a")
            await _until(lambda: seen)
            b.put(key, b"before")
            await _until(lambda: heard_by_a)
            a.close()  # killed: the context's own close later is a no-op
            await _until(lambda: len(seen) == 2)
            b.put(key, b"after")  # a must not hear it
            a.put(key, b"from the dead")  # nobody may hear it
            await asyncio.sleep(0.05)
        return heard_by_a, heard_by_b, seen

    heard_by_a, heard_by_b, seen = asyncio.run(body())
    assert heard_by_a == [b"before"]
    assert heard_by_b == [b"before", b"after"]  # a bus hears its own session's puts too
    assert [alive for _, alive in seen] == [True, False]


# Two clients of a router, in a fresh interpreter (Zenoh's shared-memory state is per process):
# 4 KB puts, past Zenoh's 3 KB threshold for moving a message into shared memory. It prints how
# many arrived and the /dev/shm segments the process has mapped.
_LARGE_PUTS = """
import asyncio, sys
from pushwatch.bus.zenoh_bus import BusConfig, open_bus, open_router
endpoint, key = sys.argv[1], sys.argv[2]
async def main():
    loop = asyncio.get_running_loop()
    got = []
    with open_router([endpoint]):
        cfg = BusConfig(connect=(endpoint,))
        with open_bus(cfg, loop) as a, open_bus(cfg, loop) as b:
            b.subscribe(key, lambda _k, p: got.append(p))
            await asyncio.sleep(0.3)
            for _ in range(5):
                a.put(key, b"x" * 4096)
                await asyncio.sleep(0.05)
            for _ in range(100):
                if len(got) == 5:
                    break
                await asyncio.sleep(0.02)
            with open("/proc/self/maps") as maps:
                shm = {line.split()[-1] for line in maps if line.rstrip().endswith(".zenoh")}
            print(len(got), sorted(shm))
asyncio.run(main())
"""


def test_large_messages_do_not_map_zenoh_shared_memory(endpoint: str, run_id: str) -> None:
    """With Zenoh's default, the first put of 3 KB or more makes a 16 MiB pool in /dev/shm that
    every receiving process on the host maps (+19 MB of RSS each, bench_soak). Ours is off."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", _LARGE_PUTS, endpoint, f"pushwatch/{run_id}/big"],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert out.stdout.split() == ["5", "[]"]
