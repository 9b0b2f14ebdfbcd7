"""Time to analyse a 1-million-message recording (timeline + metrics; figures separately).

The recording is made from a real `paper_static` run: its bus messages are repeated with
headers (tick, seq, stamp) shifted so that the result reads as one long, gap-free run, then
`pushwatch analyze`'s loading and metrics are timed on it. The baseline beside it is reading
the same file's messages without decoding them (the floor any analysis has to pay).

    .venv/bin/python benchmarks/bench_analyze.py [--messages N]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import msgspec
from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bus_schemas import codec  # noqa: E402
from bus_schemas.keys import relative_key  # noqa: E402
from pushwatch.analysis.figures import write_figures  # noqa: E402
from pushwatch.analysis.metrics import compute_metrics  # noqa: E402
from pushwatch.analysis.timeline import load_timeline  # noqa: E402
from pushwatch.launch.spec import RunSpec, command  # noqa: E402
from pushwatch.recording import RecordingWriter, iter_messages, read_metadata  # noqa: E402

ONCE = ("truth/world", "truth/summary")


def record_seed_run(folder: Path) -> Path:
    path = folder / "seed.mcap"
    spec = RunSpec(scenario="paper_static", recording_path=str(path), progress=False)
    subprocess.run(command(spec), cwd=ROOT, check=True, capture_output=True)
    return path


def tile(seed: Path, out: Path, target: int) -> int:
    msgs = [x for x in iter_messages(seed) if relative_key(x.topic) is not None]
    once = [x for x in msgs if x.topic.endswith(ONCE)]
    body = [x for x in msgs if not x.topic.endswith(ONCE)]
    decoded = [
        (x, codec.decode(kind, x.payload)) for x in body if (kind := codec.type_for_topic(x.topic))
    ]
    ticks = 1 + max(msg.header.tick for _, msg in decoded)
    per_key: dict[str, int] = {}
    for x, _ in decoded:
        per_key[x.topic] = per_key.get(x.topic, 0) + 1
    span_ns = body[-1].log_time_ns - body[0].log_time_ns + 1
    period_ns = 100_000_000
    reps = max(1, -(-(target - len(once)) // len(decoded)))  # ceil: at least the target
    written = 0
    with out.open("wb") as stream, RecordingWriter(stream, metadata=read_metadata(seed)) as w:
        world = next(x for x in once if x.topic.endswith("truth/world"))
        w.write(world.topic, world.payload, log_time_ns=world.log_time_ns, publish_time_ns=0)
        for k in range(reps):
            for x, msg in decoded:
                h = msg.header
                header = msgspec.structs.replace(
                    h, tick=h.tick + k * ticks, seq=h.seq + k * per_key[x.topic],
                    stamp_ns=h.stamp_ns + k * ticks * period_ns,
                )  # fmt: skip
                payload = codec.encode(msgspec.structs.replace(msg, header=header))
                w.write(x.topic, payload, log_time_ns=x.log_time_ns + k * span_ns,
                        publish_time_ns=header.stamp_ns)  # fmt: skip
                written += 1
        written += 1
    return written


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=1_000_000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        big = folder / "big.mcap"
        count = tile(record_seed_run(folder), big, args.messages)
        started = time.perf_counter()
        raw = sum(1 for _ in iter_messages(big))
        read_s = time.perf_counter() - started
        started = time.perf_counter()
        timeline = load_timeline(big)
        metrics = compute_metrics(timeline)
        analyse_s = time.perf_counter() - started
        started = time.perf_counter()
        write_figures(timeline, metrics, folder / "figures")
        figures_s = time.perf_counter() - started
    table = Table(title=f"analysis of a {count:,}-message recording ({raw:,} read back)")
    table.add_column("step")
    table.add_column("seconds", justify="right")
    table.add_column("msgs/s", justify="right")
    table.add_row("read only, no decoding (baseline)", f"{read_s:.2f}", f"{raw / read_s:,.0f}")
    table.add_row(
        "load timeline + metrics (validated decode)", f"{analyse_s:.2f}", f"{raw / analyse_s:,.0f}"
    )
    table.add_row("five figures", f"{figures_s:.2f}", "-")
    Console().print(table)
    print(f"mean deviation over the tiled run: {metrics.mean_deviation_m:.6f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
