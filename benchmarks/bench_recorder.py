"""The recorder process over the bus: sustained throughput with nothing lost, against the raw
MCAP writer on the same messages in the same run.

Publisher processes send N real bus messages (poses, commands, states of a run, gap-free
per-key sequence numbers) as fast as Zenoh lets them (congestion control BLOCK: nothing is
dropped on the way) through an embedded router to a `pushwatch record` process. The keys are
shared out among the publishers (each key's messages come from one of them, in order), and
they start together: one Python publisher offers less than the recorder takes, so with one
the figure would be the publisher's. The figure is the number of messages in the finished
file divided by the span of their receive times, and the loss is what the per-key sequence
numbers say is missing. The baseline is `mcap.writer.Writer` writing the same messages in
this process. Runs are repeated (recorder, then raw writer) and medians reported, since the
machine is shared and every figure is noisy.

    .venv/bin/python benchmarks/bench_recorder.py [--messages N] [--publishers P] [--repeat R]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import secrets
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.bench_recording_io import bus_messages, write_raw  # noqa: E402
from bus_schemas import codec  # noqa: E402
from bus_schemas import messages as m  # noqa: E402
from bus_schemas.keys import RunKeys, relative_key  # noqa: E402
from pushwatch.bus.zenoh_bus import BusConfig, open_bus, open_router  # noqa: E402
from pushwatch.recording import channel_report, iter_messages  # noqa: E402

RATE_TARGET = 200_000
RATIO_TARGET = 0.65
PUBLISHER = "benchpub"


def messages_for(run_id: str, count: int) -> list[tuple[str, bytes]]:
    return [
        (key.replace("pushwatch/bench/", f"pushwatch/{run_id}/"), payload)
        for key, payload, _, _ in bus_messages(count)
    ]


def share(
    messages: list[tuple[str, bytes]], index: int, publishers: int
) -> list[tuple[str, bytes]]:
    """Publisher ``index``'s part: all messages of every ``publishers``-th key, in order."""
    keys = sorted({key for key, _ in messages})
    mine = set(keys[index::publishers])
    return [(key, payload) for key, payload in messages if key in mine]


async def publish(endpoint: str, run_id: str, count: int, index: int, publishers: int) -> None:
    """One publisher: wait for the recorder and the other publishers, send, report on stdout.

    Publisher 0 also ends the run: once the others are gone, it sends the summary."""
    keys = RunKeys(run_id)
    batch = share(messages_for(run_id, count), index, publishers)
    loop = asyncio.get_running_loop()
    with open_bus(BusConfig(connect=(endpoint,)), loop) as bus:
        alive: set[str] = set()
        changed = asyncio.Event()

        def on_alive(key: str, up: bool) -> None:
            (alive.add if up else alive.discard)(key.rsplit("/", 1)[-1])
            changed.set()

        bus.watch_alive(keys.all_alive, on_alive)
        bus.declare_alive(keys.alive(f"{PUBLISHER}{index}"))
        everyone = {"recorder"} | {f"{PUBLISHER}{i}" for i in range(publishers)}
        await _until(changed, lambda: everyone <= alive, 30)
        await asyncio.sleep(0.3)
        put = bus.put
        started, cpu_started = time.time(), time.process_time()
        for key, payload in batch:
            put(key, payload)
        ended, cpu = time.time(), time.process_time() - cpu_started
        print(json.dumps({"count": len(batch), "start": started, "end": ended, "cpu_s": cpu}))
        sys.stdout.flush()
        if index != 0:
            await asyncio.sleep(0.5)
            return
        others = everyone - {"recorder", f"{PUBLISHER}0"}
        await _until(changed, lambda: not (others & alive), 60)
        await asyncio.sleep(0.5)  # the last batches leave before the summary ends the recorder
        header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
        bus.put(keys.summary, codec.encode(_summary(header)))
        await asyncio.sleep(0.5)


async def _until(changed: asyncio.Event, done: object, timeout_s: float) -> None:
    async def wait() -> None:
        while not done():  # type: ignore[operator]
            changed.clear()
            await changed.wait()

    await asyncio.wait_for(wait(), timeout_s)


def _summary(header: m.Header) -> m.RunSummary:
    return m.RunSummary(
        header=header, success=True, reason="benchmark", scenario="bench", sim_time_s=0.0,
        final_distance_m=0.0, mean_deviation_m=0.0, max_deviation_m=0.0, obstacle_collisions=0,
        wheel_limit_violations=0, ticks=0, seed=0, clock="lockstep", deterministic=True,
    )  # fmt: skip


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


@dataclass(frozen=True)
class RecorderRun:
    recorded: int
    missing: int
    rate: float  # messages / span of their receive times
    cpu_s: float  # the recorder process, all threads, start-up included
    offered: float  # what the publishers sent: messages / (last end - first start)
    publisher_busy: float  # their CPU time in the send loops / their wall time there


def recorder_run(count: int, publishers: int, folder: Path) -> RecorderRun:
    """One run over the bus: a router, a `pushwatch record` process and the publishers."""
    run_id = f"bench-{secrets.token_hex(3)}"
    endpoint = free_endpoint()
    path = folder / "bus.mcap"
    with open_router([endpoint]):
        rec = subprocess.Popen(
            [sys.executable, "-m", "pushwatch", "record", str(path), "--connect", endpoint,
             "--run-id", run_id],
            cwd=ROOT,
        )  # fmt: skip
        pubs = [
            subprocess.Popen(
                [
                    sys.executable,
                    __file__,
                    "--publisher",
                    endpoint,
                    run_id,
                    str(count),
                    str(i),
                    str(publishers),
                ],
                cwd=ROOT,
                stdout=subprocess.PIPE,
                text=True,
            )
            for i in range(publishers)
        ]
        try:
            reports = [json.loads(pub.communicate(timeout=600)[0]) for pub in pubs]
            rec_cpu_s = _cpu_of(rec, timeout_s=60)
        finally:
            procs: list[subprocess.Popen[Any]] = [*pubs, rec]
            for proc in procs:
                if proc.poll() is None:
                    proc.kill()
    channels = [c for c in channel_report(path) if relative_key(c.topic) is not None]
    data = [c for c in channels if not c.topic.endswith("/summary")]
    recorded = sum(c.count for c in data)
    missing = sum(c.missing for c in data) + (count - recorded if recorded < count else 0)
    # The recorder's pace: when it received them (publish time; log time is simulation time).
    topics = [c.topic for c in data]
    first = min(msg.publish_time_ns for msg in iter_messages(path, keys=topics))
    last = max(msg.publish_time_ns for msg in iter_messages(path, keys=topics))
    sent = sum(r["count"] for r in reports)
    span = max(r["end"] for r in reports) - min(r["start"] for r in reports)
    busy = sum(r["cpu_s"] for r in reports) / sum(r["end"] - r["start"] for r in reports)
    return RecorderRun(
        recorded, missing, recorded / ((last - first) / 1e9), rec_cpu_s, sent / span, busy
    )


def _cpu_of(proc: subprocess.Popen[bytes], timeout_s: float) -> float:
    """Wait for ``proc`` and return the CPU seconds it used (user + system)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        pid, _status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            proc.returncode = 0
            return usage.ru_utime + usage.ru_stime
        time.sleep(0.05)
    raise TimeoutError("recorder did not finish")


def raw_rate(count: int, folder: Path) -> float:
    msgs = bus_messages(count)
    started = time.perf_counter()
    write_raw(folder / "raw.mcap", msgs, 128 * 1024)
    return count / (time.perf_counter() - started)


def main() -> int:
    if len(sys.argv) == 7 and sys.argv[1] == "--publisher":
        endpoint, run_id, count, index, publishers = sys.argv[2:]
        asyncio.run(publish(endpoint, run_id, int(count), int(index), int(publishers)))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=500_000)
    parser.add_argument("--publishers", type=int, default=2, help="publisher processes")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each, medians reported")
    args = parser.parse_args()
    runs: list[RecorderRun] = []
    raws: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            runs.append(recorder_run(args.messages, args.publishers, Path(tmp)))
            raws.append(raw_rate(args.messages, Path(tmp)))
    console = Console(width=max(Console().width, 110))
    table = Table(title=f"{args.messages:,} messages, ~200 B JSON each, {args.publishers} "
                        f"publisher(s), {os.cpu_count()} CPUs")  # fmt: skip
    for name in ("run", "recorder msgs/s", "lost", "raw writer msgs/s", "ratio", "offered msgs/s",
                 "publishers busy", "recorder CPU µs/msg"):  # fmt: skip
        table.add_column(name, justify="right")
    for i, (run, raw) in enumerate(zip(runs, raws, strict=True)):
        table.add_row(
            str(i + 1), f"{run.rate:,.0f}", str(run.missing), f"{raw:,.0f}",
            f"{run.rate / raw:.2f}", f"{run.offered:,.0f}", f"{run.publisher_busy:.0%}",
            f"{run.cpu_s / run.recorded * 1e6:.1f}",
        )  # fmt: skip
    rate = statistics.median(r.rate for r in runs)
    raw = statistics.median(raws)
    ratio = statistics.median(r.rate / w for r, w in zip(runs, raws, strict=True))
    missing = sum(r.missing for r in runs)
    per_msg_us = statistics.median(r.cpu_s / r.recorded * 1e6 for r in runs)
    table.add_row(
        "median", f"{rate:,.0f}", str(missing), f"{raw:,.0f}", f"{ratio:.2f}",
        f"{statistics.median(r.offered for r in runs):,.0f}",
        f"{statistics.median(r.publisher_busy for r in runs):.0%}", f"{per_msg_us:.1f}",
    )  # fmt: skip
    console.print(table)
    print("recorder: `pushwatch record` over Zenoh, a separate process; raw writer: "
          "mcap.writer.Writer in process, no bus; recorder CPU: all its threads, start-up "
          "included; publishers busy: their CPU time while sending / wall time (well below "
          "100 %: they were held back by back-pressure or by a busy machine)")  # fmt: skip
    ok_rate = rate >= RATE_TARGET and missing == 0
    print(f"median recorder / raw writer = {ratio:.2f} (target ≥ {RATIO_TARGET}); "
          f"≥ {RATE_TARGET:,} msgs/s with zero loss: {'yes' if ok_rate else 'NO'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
