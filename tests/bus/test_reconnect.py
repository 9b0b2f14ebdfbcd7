"""Issue 11: a process that loses its link to the router keeps running and gets it back.

Zenoh's client reconnects by itself, for ever, paced by ``connect/retry``, which the one place
configs are built sets to retry quickly (``RECONNECT_RETRY``). The cut is made by the test
double of tests/harness/link_cut.py: a TCP proxy that resets the link and refuses new
connections for a while.
"""

from __future__ import annotations

import asyncio
import json
import socket
import time
from pathlib import Path

import pytest

from pushwatch.bus.outbox import Outbox
from pushwatch.bus.zenoh_bus import RECONNECT_RETRY, BusConfig, _zenoh_config, open_bus
from tests.harness.link_cut import CuttableProxy, proxied


def _retry(cfg: BusConfig) -> object:
    return json.loads(_zenoh_config(cfg).get_json("connect/retry"))


def test_every_config_built_here_retries_quickly_unless_its_file_says_otherwise(
    tmp_path: Path,
) -> None:
    ours = {
        **RECONNECT_RETRY,
        "period_increase_factor": float(RECONNECT_RETRY["period_increase_factor"]),
    }
    for mode in ("client", "peer", "router"):
        assert _retry(BusConfig(mode=mode)) == ours
    plain = tmp_path / "plain.json5"
    plain.write_text('{ mode: "client" }')
    assert _retry(BusConfig(config_file=str(plain))) == ours
    own = tmp_path / "own.json5"
    own.write_text('{ mode: "client", connect: { retry: { period_init_ms: 7 } } }')
    assert _retry(BusConfig(config_file=str(own))) == {
        "period_init_ms": 7, "period_max_ms": None, "period_increase_factor": None,
    }  # fmt: skip


def test_the_proxy_relays_cuts_refuses_and_reopens() -> None:
    """The test double itself: bytes pass; a cut resets what it carries (both sides) and
    refuses connections for as long as asked; then it relays again, on the same port."""
    with socket.create_server(("127.0.0.1", 0)) as upstream:
        upstream.settimeout(5)
        with CuttableProxy(upstream.getsockname()[1], lifetime_s=30) as proxy:
            client = socket.create_connection(("127.0.0.1", proxy.port), timeout=5)
            inner, _ = upstream.accept()
            client.sendall(b"ping")
            assert inner.recv(4) == b"ping"
            record = proxy.cut(0.5)
            assert record.reset == 1
            for side in (client, inner):
                with pytest.raises(ConnectionResetError):
                    side.recv(1)
                side.close()
            with pytest.raises(ConnectionRefusedError):
                socket.create_connection(("127.0.0.1", proxy.port), timeout=1)
            proxy.wait_healed(record)
            assert record.ended is not None and record.ended - record.started >= 0.5
            again = socket.create_connection(("127.0.0.1", proxy.port), timeout=5)
            inner, _ = upstream.accept()
            again.sendall(b"pong")
            assert inner.recv(4) == b"pong"
            again.close()
            inner.close()
            assert proxy.accepted == 2
    assert not proxy.running  # stopped with its block


@pytest.mark.parametrize("cut_s", [0.5, 2.0])
def test_a_client_whose_link_is_cut_reconnects_and_is_seen_again(
    router: str, run_id: str, cut_s: float
) -> None:
    """The client's session survives the cut; others see its token go and come back; it sees
    its own link go and come back (watch_link); its messages flow again, all within a retry
    period (and a handshake) of the link's return."""
    prefix = f"pushwatch/{run_id}"

    async def body() -> tuple[float, list[bool], float]:
        loop = asyncio.get_running_loop()
        seen: list[tuple[float, bool]] = []
        got: list[float] = []
        links: list[bool] = []
        with proxied(router, lifetime_s=60) as proxy:
            cfg = BusConfig(connect=(proxy.endpoint,))
            with open_bus(cfg, loop) as cut, open_bus(BusConfig(connect=(router,)), loop) as other:
                other.watch_alive(f"{prefix}/alive/*", lambda _k, a: seen.append((loop.time(), a)))
                other.subscribe(f"{prefix}/events/cut", lambda _k, _p: got.append(loop.time()))
                cut.watch_link(links.append)
                cut.declare_alive(f"{prefix}/alive/cut")
                out = Outbox(cut, "cut")
                await _until(lambda: [a for _, a in seen] == [True] and links == [True])
                record = proxy.cut(cut_s)
                await _until(lambda: len(seen) == 3 and record.ended is not None, cut_s + 5)
                assert [a for _, a in seen] == [True, False, True]
                assert record.ended is not None
                back_s = seen[2][0] - record.ended
                out.event(f"{prefix}/events/cut", 0, 0, "after", "the cut")
                await _until(lambda: bool(got))
                return back_s, links, got[0] - record.ended

    back_s, links, first_message_s = asyncio.run(body())
    retry_s = RECONNECT_RETRY["period_max_ms"] / 1000
    assert 0 <= back_s < retry_s + 0.3, back_s
    assert first_message_s < retry_s + 0.5, first_message_s
    assert links == [True, False, True]


async def _until(predicate: object, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        await asyncio.sleep(0.005)
