"""Hostile input: every decoder of the contract, and a live run, against malformed payloads.

A decoder may do exactly two things with a payload: return a message that satisfies every
constraint of its type, or raise ``msgspec.DecodeError`` (``ValidationError`` is a subclass).
Anything else — another exception, a NaN or an out-of-range number let through, a hang — is a
hole through which one bad packet could reach the strategy or the physics.
"""

from __future__ import annotations

import asyncio
import faulthandler
import json
import math
import os
import random
import signal
import subprocess
import time
from collections import Counter
from contextlib import ExitStack
from pathlib import Path

import msgspec
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import PUSHERS, ROBOTS, WATCHER, RunKeys
from pushwatch.bus.zenoh_bus import Bus, BusConfig, BusError, open_bus
from pushwatch.launch.report import last_report
from pushwatch.launch.spec import RunSpec, command
from tests.fuzz import payloads as fz

SEED = 20_260_505
PER_TYPE = 9_000  # x 12 message types: 108,000 payloads
MIN_PAYLOADS = 100_000
SLOWEST_CALL_S = 0.5
WATCHDOG_S = 240  # a hang in C code cannot be interrupted: dump the stacks and exit instead


def check_one(kind: type[m.Message], payload: bytes | memoryview) -> str:
    """'ok', 'invalid' or 'malformed'; raises AssertionError for anything else."""
    try:
        msg = codec.decode(kind, payload)
    except msgspec.ValidationError:
        return "invalid"
    except msgspec.DecodeError:
        return "malformed"
    broken = list(fz.violations(msg, fz.type_info(kind)))
    assert not broken, f"{kind.__name__} accepted {bytes(payload)[:300]!r}: {broken[:3]}"
    again = codec.decode(kind, codec.encode(msg))
    assert again == msg, f"{kind.__name__}: does not survive a round trip: {msg!r}"
    return "ok"


def test_every_decoder_returns_a_valid_message_or_raises_decode_error() -> None:
    rng = random.Random(SEED)
    others = [fz.encode(fz.valid_message(k, rng)) for k in m.MESSAGE_TYPES for _ in range(4)]
    outcomes: Counter[tuple[str, str]] = Counter()
    unexpected: list[str] = []
    slowest = (0.0, "")
    started = time.perf_counter()
    faulthandler.dump_traceback_later(WATCHDOG_S, exit=True)
    try:
        for kind in m.MESSAGE_TYPES:
            for how, data in fz.payloads(kind, rng, PER_TYPE, others):
                # Sometimes decode as another type (a message on the wrong key), and sometimes
                # from a memoryview, as Zenoh's buffers may hand it over.
                target = rng.choice(m.MESSAGE_TYPES) if rng.random() < 0.1 else kind
                payload: bytes | memoryview = memoryview(data) if rng.random() < 0.1 else data
                t0 = time.perf_counter()
                try:
                    outcome = check_one(target, payload)
                except Exception as err:  # the point: nothing else may come out
                    unexpected.append(f"{target.__name__} {how}: {err!r} for {data[:200]!r}")
                    continue
                took = time.perf_counter() - t0
                if took > slowest[0]:
                    slowest = (took, f"{target.__name__} {how} {len(data)} B")
                outcomes[how if target is kind else "wrong type", outcome] += 1
    finally:
        faulthandler.cancel_dump_traceback_later()
    elapsed = time.perf_counter() - started
    total = sum(outcomes.values()) + len(unexpected)
    print(f"\n{total} payloads in {elapsed:.1f} s; slowest decode {slowest}; {dict(outcomes)}")

    assert not unexpected, "\n".join(unexpected[:20])
    assert total >= MIN_PAYLOADS
    assert slowest[0] < SLOWEST_CALL_S, slowest
    # Every generated valid message decodes: the generator knows the contract ...
    assert outcomes["valid", "invalid"] == outcomes["valid", "malformed"] == 0
    # ... and the corpus is varied: each way of breaking a payload was really exercised.
    for how in ("structural", "bytes", "both"):
        assert outcomes[how, "invalid"] > 500 and outcomes[how, "malformed"] > 500, outcomes
    assert outcomes["wrong type", "invalid"] > 500


@settings(max_examples=1500, derandomize=True, database=None, deadline=None)
@given(kind=st.sampled_from(m.MESSAGE_TYPES), data=st.binary(max_size=2048))
def test_random_bytes(kind: type[m.Message], data: bytes) -> None:
    assert check_one(kind, data) in ("invalid", "malformed")


_scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**80), max_value=2**80)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=80)
)
_json = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=12), inner),
    max_leaves=40,
)


@settings(
    max_examples=1000,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(kind=st.sampled_from(m.MESSAGE_TYPES), value=_json, seed=st.integers(0, 2**32))
def test_json_documents_and_messages_with_one_field_replaced(
    kind: type[m.Message], value: object, seed: int
) -> None:
    """Any JSON document (NaN and Infinity literals included), alone and as one field's value."""
    text = json.dumps(value, allow_nan=True).encode("utf-8", errors="surrogatepass")
    check_one(kind, text)
    msg = fz.valid_message(kind, random.Random(seed))
    field = random.Random(seed).choice(sorted(msg))
    check_one(
        kind, json.dumps({**msg, field: value}, allow_nan=True).encode(errors="surrogatepass")
    )


def test_type_for_key_never_raises() -> None:
    rng = random.Random(SEED)
    chunks = ["pushwatch", "run1", "sim", "agent", "truth", "events", "*", "**", "", "@", "$*",
              "pusher_l", "cmd", "pose", "clock", "state", "\u0000", "日本", "a" * 300]  # fmt: skip
    for _ in range(20_000):
        key = "/".join(rng.choice(chunks) for _ in range(rng.randint(0, 7)))
        kind = codec.type_for_key(key)
        assert kind is None or kind in m.MESSAGE_TYPES


# ---- a live run under a stream of malformed payloads

LIVE_PER_TICK = 12  # payloads published per simulator tick seen: ~5,000 over paper_static
LIVE_MIN_SENT = 3_000
LIVE_TIMEOUT_S = 90.0


def victim_keys(keys: RunKeys) -> dict[str, type[m.Message]]:
    """Every key the agents and the simulator subscribe to, with the type each expects."""
    found: dict[str, type[m.Message]] = {keys.clock: m.ClockTick, keys.perception: m.Perception}
    for robot in ROBOTS:
        found[keys.pose(robot)] = m.RobotPose
        found[keys.command(robot)] = m.WheelCommand
    found[keys.lidar(WATCHER)] = m.LidarScan
    found[keys.target(WATCHER)] = m.TargetSighting
    for pusher in PUSHERS:
        found[keys.box_sensing(pusher)] = m.BoxSensing
        found[keys.state(pusher)] = m.AgentState
    return found


def malformed_pool(kinds: dict[str, type[m.Message]], per_key: int) -> list[tuple[str, bytes]]:
    """Payloads that the key's own decoder rejects: broken, not forged (forging is the ACL's
    business, see tests/deploy/test_acl.py)."""
    rng = random.Random(SEED + 1)
    others = [fz.encode(fz.valid_message(k, rng)) for k in m.MESSAGE_TYPES]
    pool = []
    for key, kind in kinds.items():
        made = 0
        for _how, data in fz.payloads(kind, rng, per_key * 3, others):
            if check_one(kind, data) != "ok":
                pool.append((key, data))
                made += 1
                if made == per_key:
                    break
    rng.shuffle(pool)
    return pool


async def _connect(stack: ExitStack, endpoint: str, timeout_s: float) -> Bus:
    """A client session, retried until the launcher's router listens."""
    loop = asyncio.get_running_loop()
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return stack.enter_context(open_bus(BusConfig(connect=(endpoint,)), loop))
        except BusError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.05)


async def flood(run_id: str, endpoint: str, launcher: subprocess.Popen[bytes]) -> dict[str, int]:
    """Publish malformed payloads on every victim key, a few per simulator tick, until the end."""
    keys = RunKeys(run_id)
    pool = malformed_pool(victim_keys(keys), per_key=500)
    ours = {p for _, p in pool}
    seen = {"tick": -1, "first_tick": -1, "last_tick": -1, "sent": 0, "echoed": 0, "summary": 0}
    tick_event = asyncio.Event()

    def on_clock(_key: str, payload: bytes) -> None:
        try:
            tick = codec.decode(m.ClockTick, payload).header.tick
        except codec.DecodeError:
            return  # one of ours
        seen["tick"] = max(seen["tick"], tick)
        tick_event.set()

    def on_echo(_key: str, payload: bytes) -> None:
        if payload in ours:
            seen["echoed"] += 1

    def on_summary(_key: str, _payload: bytes) -> None:
        seen["summary"] += 1

    with ExitStack() as stack:
        bus = await _connect(stack, endpoint, timeout_s=20.0)
        bystander = await _connect(stack, endpoint, timeout_s=5.0)
        bus.subscribe(keys.clock, on_clock)
        bus.subscribe(keys.summary, on_summary)
        bystander.subscribe(f"{keys.prefix}/**", on_echo)
        # Only now may the run start (it waits for this token): the flood covers it from tick 0.
        bus.declare_alive(keys.alive(FLOODER))
        # The first share leaves at once, before this loop can sleep: the run cannot have
        # started yet (it waits for the token above), so the flood covers it from tick 0
        # however late a loaded machine wakes this loop up afterwards.
        seen["first_tick"] = seen["tick"]  # -1: no tick yet
        i = 0
        while i < LIVE_PER_TICK:
            key, payload = pool[i]
            bus.put(key, payload)
            i += 1
        deadline = time.monotonic() + LIVE_TIMEOUT_S
        while not seen["summary"] and launcher.poll() is None and time.monotonic() < deadline:
            tick_event.clear()
            try:
                await asyncio.wait_for(tick_event.wait(), 0.5)
            except TimeoutError:
                continue
            # LIVE_PER_TICK for every tick so far, however late this loop wakes up.
            while i < (seen["tick"] - seen["first_tick"] + 1) * LIVE_PER_TICK:
                key, payload = pool[i % len(pool)]
                bus.put(key, payload)
                i += 1
            seen["sent"] = i
            seen["last_tick"] = seen["tick"]
        await asyncio.sleep(0.3)  # let the bystander's last deliveries land
    return seen


FLOODER = "flooder"


def live_run(run_id: str, endpoint: str) -> RunSpec:
    return RunSpec(
        scenario="paper_static", run_id=run_id, listen=endpoint, record=False, progress=False,
        json_report=True, wait_for=(FLOODER,),
    )  # fmt: skip


def test_a_live_lockstep_run_survives_thousands_of_malformed_payloads(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    log = tmp_path / "launcher.log"
    argv = command(live_run(run_id, endpoint))
    with log.open("wb") as err:
        launcher = subprocess.Popen(
            argv,
            stdout=subprocess.PIPE,
            stderr=err,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    try:
        seen = asyncio.run(flood(run_id, endpoint, launcher))
        out, _ = launcher.communicate(timeout=LIVE_TIMEOUT_S)
    finally:
        if launcher.poll() is None:
            os.killpg(launcher.pid, signal.SIGKILL)
            launcher.wait()
    stderr = log.read_text(errors="replace")[-3000:]
    print(f"\nlive flood: {seen}")

    assert launcher.returncode == 0, stderr
    summary = last_report(out)
    assert summary.success is True, summary
    assert summary.reason == "box delivered to the truck"
    assert summary.obstacle_collisions == 0 and summary.wheel_limit_violations == 0
    assert summary.deterministic is True, "a lockstep deadline tripped"
    assert seen["sent"] >= LIVE_MIN_SENT, seen
    assert summary.ticks is not None
    assert seen["first_tick"] == -1 and seen["last_tick"] >= summary.ticks - 20, seen
    # The router really delivered them: a bystander on the same keys got nearly all.
    assert seen["echoed"] >= 0.9 * seen["sent"], seen
    assert summary.mean_deviation_m is not None and math.isfinite(summary.mean_deviation_m)
    # ... and every process saw its share and refused it, as the summary reports.
    rejected = summary.rejected_messages
    assert set(rejected) == {"sim", "watcher", "pusher_l", "pusher_r"}, rejected
    assert all(n > 0 for n in rejected.values()), rejected


async def _junk_on(key: str, run_id: str, endpoint: str, launcher: subprocess.Popen[bytes]) -> None:
    keys = RunKeys(run_id)
    ticks: list[int] = []
    with ExitStack() as stack:
        bus = await _connect(stack, endpoint, timeout_s=20.0)
        bus.subscribe(keys.clock, lambda _k, _p: ticks.append(1))
        bus.declare_alive(RunKeys(run_id).alive(FLOODER))  # the run starts now
        deadline = time.monotonic() + LIVE_TIMEOUT_S
        while len(ticks) < 20 and launcher.poll() is None and time.monotonic() < deadline:
            await asyncio.sleep(0.01)
        for _ in range(5):
            bus.put(key, b"junk")
        await asyncio.sleep(0.3)


def test_junk_on_the_verdict_key_does_not_end_the_run(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    argv = command(live_run(run_id, endpoint))
    launcher = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, start_new_session=True
    )
    try:
        asyncio.run(_junk_on(RunKeys(run_id).summary, run_id, endpoint, launcher))
        out, _ = launcher.communicate(timeout=LIVE_TIMEOUT_S)
    finally:
        if launcher.poll() is None:
            os.killpg(launcher.pid, signal.SIGKILL)
            launcher.wait()
    summary = last_report(out)
    assert summary.success is True, summary
