"""How fast a cut link comes back, and what a blip costs a run (issue 11).

1. **Reconnection**: a client session reaches an in-process router through the cutting proxy of
   tests/harness/link_cut.py (resets the link, refuses connections while cut). After each cut
   (0.5 s and 3 s, ``--repeats`` each): the time from the proxy listening again to the client's
   new TCP connection, and to its liveliness token back in another session's sight. Side by
   side with Zenoh's default retry (1 s doubling up to 4 s), the baseline: its attempts fall
   1, 3, 7, 11, ... s after the cut, so a cut that ends just before one is back at once (3 s)
   and one that ends just after waits for the next (3.5 s: another 3.5 s).
2. **Runs**: paper_static started by hand against `pushwatch router` (tests/integration/blips.py),
   lockstep, one process's link cut for 0.5 s / 3 s at 15 s of simulation time, and the same run
   without a cut: delivered, time to goal, mean deviation, collisions, deadline tripped, and
   whether the figures (ticks, final distance, mean and max deviation) are those of the uncut
   run to the last bit.

    .venv/bin/python benchmarks/bench_reconnect.py [--repeats N] [--no-runs]
"""

from __future__ import annotations

import argparse
import asyncio
import secrets
import statistics
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pushwatch.bus.zenoh_bus import (  # noqa: E402
    RECONNECT_RETRY,
    BusConfig,
    open_bus,
    open_router,
)
from tests.conftest import free_port  # noqa: E402
from tests.harness.link_cut import proxied  # noqa: E402
from tests.integration.blips import run_with_cut  # noqa: E402

ZENOH_DEFAULT_RETRY = {"period_init_ms": 1000, "period_max_ms": 4000, "period_increase_factor": 2}
CUTS_S = (0.5, 1.5, 3.0, 3.5)
RUNS = [("none", 0.0), ("watcher", 0.5), ("watcher", 3.0), ("pusher_l", 3.0),
        ("pusher_r", 3.0), ("sim", 3.0)]  # fmt: skip
REALTIME_RUNS = [("none", 0.0), ("watcher", 3.0), ("pusher_r", 3.0), ("sim", 3.0)]


async def reconnections(
    retry: dict[str, int], cut_s: float, repeats: int
) -> list[tuple[float, float]]:
    """(link open -> new TCP connection, link open -> token back in sight) per cut, seconds."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    loop = asyncio.get_running_loop()
    out = []
    with (
        open_router([endpoint]),
        proxied(endpoint, lifetime_s=repeats * (cut_s + 10) + 30) as proxy,
    ):
        cfg = BusConfig(connect=(proxy.endpoint,), extra={"connect/retry": retry})
        with open_bus(cfg, loop) as cut, open_bus(BusConfig(connect=(endpoint,)), loop) as other:
            back: list[float] = []
            other.watch_alive(
                "bench/alive/*", lambda _k, up: back.append(time.monotonic()) if up else None
            )
            cut.declare_alive("bench/alive/cut")
            while not back:
                await asyncio.sleep(0.01)
            for _ in range(repeats):
                back.clear()
                accepted = proxy.accepted
                record = proxy.cut(cut_s)
                while not back or record.ended is None:
                    await asyncio.sleep(0.005)
                healed = record.ended
                tcp = [t for t in proxy.accept_times[accepted:] if t >= healed]
                out.append((tcp[0] - healed if tcp else float("nan"), back[0] - healed))
                await asyncio.sleep(0.3)
    return out


def median_range(values: list[float]) -> str:
    ms = [v * 1000 for v in values]
    return f"{statistics.median(ms):.0f} ms ({min(ms):.0f}–{max(ms):.0f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-runs", action="store_true", help="only the reconnection figures")
    parser.add_argument("--rate", type=float, default=4.0, help="the realtime runs' rate")
    args = parser.parse_args()
    console = Console(width=150)

    table = Table(title="Time from the link open again to the process back (median (min–max))")
    for column in ("connect/retry", "cut", "new TCP connection", "token back in sight"):
        table.add_column(column)
    for name, retry in (("pushwatch (50 ms ×2 ≤ 200 ms)", RECONNECT_RETRY),
                        ("Zenoh default (1 s ×2 ≤ 4 s)", ZENOH_DEFAULT_RETRY)):  # fmt: skip
        for cut_s in CUTS_S:
            got = asyncio.run(reconnections(retry, cut_s, args.repeats))
            table.add_row(name, f"{cut_s:g} s", median_range([a for a, _ in got]),
                          median_range([b for _, b in got]))  # fmt: skip
    console.print(table)
    if args.no_runs:
        return

    for clock, runs in (("lockstep", RUNS), ("realtime", REALTIME_RUNS)):
        console.print(runs_table(clock, runs, args.rate))


def runs_table(clock: str, runs: list[tuple[str, float]], rate: float) -> Table:
    sim_args = () if clock == "lockstep" else ("--clock", "realtime", "--rate", f"{rate:g}")
    where = clock if clock == "lockstep" else f"realtime x{rate:g}"
    table = Table(title=f"paper_static, {where}, started by hand; one link cut at 15 s")
    columns = ("cut", "delivered", "time to goal", "mean dev.", "collisions", "back after",
               "deadline", "deterministic", "figures as uncut", "wall")  # fmt: skip
    for column in columns:
        table.add_column(column)
    baseline: tuple[object, ...] | None = None
    with tempfile.TemporaryDirectory() as folder:
        for i, (process, cut_s) in enumerate(runs):
            started = time.monotonic()
            run = run_with_cut(
                Path(folder) / str(i), f"bench-{secrets.token_hex(3)}", process, cut_s,
                sim_args=sim_args,
            )  # fmt: skip
            wall = time.monotonic() - started
            s = run.summary
            assert s is not None
            tripped = "lockstep_deadline" in run.kinds("sim")
            back = run.back_after_s
            figures = (s.ticks, s.final_distance_m, s.mean_deviation_m, s.max_deviation_m)
            baseline = baseline or figures
            table.add_row(
                "none" if cut_s == 0 else f"{process} {cut_s:g} s",
                "yes" if s.success else f"no: {s.reason}",
                f"{s.sim_time_s:.1f} s",
                f"{s.mean_deviation_m * 1000:.1f} mm",
                str(s.obstacle_collisions),
                "–" if cut_s == 0 or back is None else f"{back * 1000:.0f} ms",
                "tripped" if tripped else "no",
                str(s.deterministic).lower(),
                "–" if cut_s == 0 else ("same" if figures == baseline else "differ"),
                f"{wall:.1f} s",
            )  # fmt: skip
    return table


if __name__ == "__main__":
    main()
