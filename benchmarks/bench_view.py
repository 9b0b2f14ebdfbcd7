"""What the live view costs a run: `pushwatch run paper_static --placement composed` in lockstep,
with `--view` and a connected client subscribed to every channel, beside the same run without
a view (and with a view nobody watches), alternating, medians.

Composed is the placement where the view costs the run most: it is a node on the run's own
event loop, so every message it logs and every scene it builds is time the nodes wait for.
The client is the test suite's protocol client (tests/viz/foxglove_client.py), in this
process, reading as fast as it can; it is connected before tick 0 (the run waits for the
benchmark's liveliness token, declared after the handshake), as the variants without a client
are not held at all. The target (issue 15): with a client, lockstep RTF within 10 % of without.

    .venv/bin/python benchmarks/bench_view.py [--repeat N] [--no-record] [--scenario NAME]
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bus_schemas.keys import RunKeys  # noqa: E402
from pushwatch.bus.zenoh_bus import BusConfig, open_bus  # noqa: E402
from pushwatch.launch.report import RunReport, last_report  # noqa: E402
from pushwatch.launch.spec import RunSpec, command, new_run_id  # noqa: E402
from tests.conftest import free_port  # noqa: E402
from tests.viz.foxglove_client import FoxgloveClient  # noqa: E402

GATE = "bench"
CLIENT = (
    "import asyncio, sys; from tests.viz.foxglove_client import FoxgloveClient; "
    "asyncio.run(FoxgloveClient(sys.argv[1]).run())"
)
TIMEOUT_S = 300


@dataclass
class Variant:
    name: str
    view: bool
    client: bool
    rtf: list[float] = field(default_factory=list)
    received: list[int] = field(default_factory=list)  # messages the client got (scene too)
    scenes: list[int] = field(default_factory=list)


def spec_of(variant: Variant, scenario: str, record_to: str | None) -> RunSpec:
    return RunSpec(
        scenario=scenario,
        placement="composed",
        record=record_to is not None,
        recording_path=record_to,
        progress=False,
        json_report=True,
        run_id=new_run_id(),
        listen=f"tcp/127.0.0.1:{free_port()}",
        view_port=free_port() if variant.view else None,
        wait_for=(GATE,) if variant.client else (),
    )


def once(variant: Variant, scenario: str, record: bool) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        spec = spec_of(variant, scenario, str(Path(tmp) / "b.mcap") if record else None)
        proc = subprocess.Popen(
            command(spec), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
        )
        client = FoxgloveClient(f"ws://127.0.0.1:{spec.view_port}") if variant.client else None
        if client is not None:
            asyncio.run(watched(client, spec))
        out, err = proc.communicate(timeout=TIMEOUT_S)
    if proc.returncode != 0:
        raise SystemExit(f"{variant.name}: run failed ({proc.returncode}): {err[-2000:]}")
    report: RunReport = last_report(out)
    if report.real_time_factor is None:
        raise SystemExit(f"{variant.name}: no RTF reported")
    variant.rtf.append(report.real_time_factor)
    if client is not None:
        variant.received.append(sum(len(m) for m in client.messages.values()))
        variant.scenes.append(len(client.messages.get("/foxglove/scene", [])))


async def watched(client: FoxgloveClient, spec: RunSpec) -> None:
    """Connect, then let the run start, then read until the view closes."""
    assert spec.listen is not None and spec.run_id is not None
    connected = asyncio.Event()
    client.on_connected = connected.set
    reading = asyncio.ensure_future(client.run())
    await asyncio.wait(
        (asyncio.ensure_future(connected.wait()), reading),
        timeout=TIMEOUT_S,
        return_when=asyncio.FIRST_COMPLETED,
    )
    loop = asyncio.get_running_loop()
    with open_bus(BusConfig(connect=(spec.listen,)), loop) as bus:
        bus.declare_alive(RunKeys(spec.run_id).alive(GATE))
        await asyncio.wait_for(reading, TIMEOUT_S)


def loop_cost(scenario: str, scene_max_hz: float) -> tuple[float, float, int, int]:
    """The view's own work on the run's loop, in process, on a real run's messages: CPU µs per tick
    with a client subscribed to every channel (the SDK's server, the scene), and the run's own
    stepping time per tick for scale. Free of the machine's scheduling, which the end-to-end
    figures are not."""
    import time

    from pushwatch.recording.mcap_reader import iter_messages
    from pushwatch.recording.topics import read_run_topics
    from pushwatch.viz.foxglove_ws import WebSocketSink
    from pushwatch.viz.live_view import LiveView

    with tempfile.TemporaryDirectory() as tmp:
        spec = spec_of(Variant("x", view=False, client=False), scenario, str(Path(tmp) / "r.mcap"))
        out = subprocess.run(command(spec), capture_output=True, text=True, cwd=ROOT, check=False)
        report = last_report(out.stdout)
        assert spec.run_id is not None and report.ticks and report.stepping_s
        recording = Path(tmp) / "r.mcap"
        run = read_run_topics(recording)  # the bus as it was: topics back to keys
        messages = [
            (key, m.payload)
            for m in iter_messages(recording)
            if (key := run.key(m.topic)) is not None
        ]
    keys = RunKeys(spec.run_id)
    loop = asyncio.new_event_loop()
    holder: list[LiveView] = []

    def on_subscription(client: int, channel: int, up: bool) -> None:
        loop.call_soon_threadsafe(lambda: holder[0].on_subscription(client, channel, up, 0))

    sink = WebSocketSink(host="127.0.0.1", port=0, name="bench", on_subscription=on_subscription)
    view = LiveView(keys, sink, scene_max_hz=scene_max_hz)
    holder.append(view)
    # The client in a process of its own, as Foxglove is: in this one it would take the GIL.
    reader = subprocess.Popen(
        [sys.executable, "-c", CLIENT, f"ws://127.0.0.1:{sink.port}"], cwd=ROOT,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    for key, payload in messages[:200]:  # open every channel; the client subscribes to them
        view.on_batch([(key, payload)], 0)
    deadline = time.monotonic() + 10
    while not view.caught_up() or not view.clients:
        loop.run_until_complete(asyncio.sleep(0.01))
        if time.monotonic() > deadline:
            raise SystemExit("the client did not subscribe")
    started = time.thread_time()  # CPU of this thread: the machine's other load left out
    for i, (key, payload) in enumerate(messages):
        view.on_batch([(key, payload)], time.time_ns())
        if i % 16 == 0:
            loop.run_until_complete(asyncio.sleep(0))
    spent = time.thread_time() - started
    sink.stop()
    reader.wait(TIMEOUT_S)
    per_tick_us = spent / report.ticks * 1e6
    return per_tick_us, report.stepping_s / report.ticks * 1e6, view.scenes, report.ticks


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--scenario", default="paper_static")
    parser.add_argument("--no-record", action="store_true", help="runs without the recorder")
    args = parser.parse_args()
    variants = [
        Variant("no view", view=False, client=False),
        Variant("--view, a client subscribed to every channel", view=True, client=True),
        Variant("--view, no client", view=True, client=False),
    ]
    for i in range(args.repeat):
        for variant in variants:  # alternating: the machine's load falls on each alike
            once(variant, args.scenario, not args.no_record)
        print(f"round {i + 1}/{args.repeat}: " + ", ".join(f"{v.rtf[-1]:.1f}" for v in variants))
    base = statistics.median(variants[0].rtf)
    recording = "no recording" if args.no_record else "recording"
    title = f"{args.scenario}, composed, lockstep, {recording}: medians of {args.repeat}"
    table = Table(title=title)
    for column in ("run", "RTF", "vs no view", "RTF range", "client got msgs", "scenes"):
        table.add_column(column)
    for v in variants:
        rtf = statistics.median(v.rtf)
        got = f"{statistics.median(v.received):.0f}" if v.received else "–"
        scenes = f"{statistics.median(v.scenes):.0f}" if v.scenes else "–"
        table.add_row(
            v.name, f"{rtf:.1f}", f"{(rtf / base - 1) * 100:+.1f} %",
            f"{min(v.rtf):.1f}–{max(v.rtf):.1f}", got, scenes,
        )  # fmt: skip
    Console().print(table)
    for hz, what in ((0.0, "a scene every tick (no wall-clock limit)"), (30.0, "scenes ≤ 30 Hz")):
        per_tick, tick, built, ticks = loop_cost(args.scenario, hz)
        print(
            f"the view's work on the loop, in process, a client subscribed to every channel, "
            f"{what}: {per_tick:.0f} µs CPU per tick ({built} scenes, {ticks} ticks), against "
            f"{tick:.0f} µs wall per tick of the composed run itself "
            f"({per_tick / tick * 100:.1f} %)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
