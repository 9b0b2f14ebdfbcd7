"""Memory under a long realtime run: each process's RSS slope after warm-up, beside a baseline.

Starts `pushwatch run` in realtime (rate 1, processes placement, recording on) on
``benchmarks/scenarios/soak_long_chase.toml`` — a truck 1 km ahead drifting sideways: an hour
of the same steady work for every process (mapping, formation tracking a moving target,
physics, recording) and no end of the run to wait for — and samples every process's memory
from /proc/PID/status every few seconds: the launcher (it hosts the embedded router), the
recorder, the simulator, the watcher and both pushers (the launcher's children). After
``--minutes`` it stops the run with SIGINT, as a user's Ctrl-C would, and checks from the
recording that the run went on the whole time.

The baseline, in the same run: a bare process holding a Zenoh client session on the same
router through pushwatch's bus layer, subscribed to everything the run publishes (as the
recorder is) and putting a small message at the control rate, with no node behind it. What
grows there is Zenoh's and the runtime's, not our nodes'.

Per process: RSS at the start, at the end of warm-up and at the end; the least-squares slope
after warm-up in MB/min, of the whole RSS and of its private anonymous part (RssAnon: heap,
arenas, thread stacks; the rest is files and shared memory, RssShmem, shown too); and the
largest rise between two samples, and when. Options for finding out *what* grows:

* ``--smaps``: the mappings of /proc/PID/smaps whose RSS grew most from warm-up to the end
  ([heap], an anonymous glibc arena, a /dev/shm segment, a library);
* ``--explain-jumps MB``: the same, between two samples, for every rise of at least MB;
* ``--tracemalloc``: every Python process traces its heap (benchmarks/soak_trace) and the
  Python lines whose allocations grew most from warm-up to the end are printed. Tracing
  allocates for every block, on the allocating thread (Zenoh's too), so RSS figures of a traced
  run are inflated: take the slopes from a run without it.

Not part of CI: it takes as long as it is told to.

    .venv/bin/python benchmarks/bench_soak.py [--minutes 12] [--warmup-s 120] [--interval-s 5]
        [--csv FILE] [--smaps] [--explain-jumps MB] [--tracemalloc] [--no-baseline]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import csv
import itertools
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pushwatch.launch.launcher import free_loopback_endpoint  # noqa: E402
from pushwatch.launch.report import ReportError, last_report  # noqa: E402
from pushwatch.launch.spec import RunSpec, command  # noqa: E402

SCENARIO = ROOT / "benchmarks" / "scenarios" / "soak_long_chase.toml"
TRACE_HOOK = ROOT / "benchmarks" / "soak_trace"  # its sitecustomize.py traces each process
NODES = {"recorder", "sim", "watcher", "pusher_l", "pusher_r"}  # the launcher's children
BASELINE_NAME = "baseline (Zenoh session)"
BASELINE_PUT_HZ = 10.0  # the control rate: as often as an agent publishes
BASELINE_PAYLOAD = b'{"header":{"sender":"baseline","seq":0,"tick":0},"x_m":0.0}' * 4
STATUS_FIELDS = ("VmRSS", "RssAnon", "RssShmem")


@dataclass
class Sample:
    t_s: float  # since the launcher started
    rss_mb: float
    anon_mb: float
    shmem_mb: float


@dataclass
class Series:
    """One process's samples, and what --smaps / --explain-jumps found in it."""

    name: str
    pid: int
    samples: list[Sample] = field(default_factory=list)
    smaps_at_warmup: dict[str, int] | None = None
    smaps_at_end: dict[str, int] | None = None
    smaps_last: dict[str, int] | None = None  # --explain-jumps: at the previous sample
    jumps: list[tuple[float, float, dict[str, int]]] = field(default_factory=list)


def read_status(pid: int) -> dict[str, float] | None:
    """VmRSS, RssAnon, RssShmem in MB from /proc/PID/status; None once the process is gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    found: dict[str, float] = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key in STATUS_FIELDS:
            found[key] = int(value.split()[0]) / 1024.0  # kB
    return found if "VmRSS" in found else None  # a zombie has none


def read_smaps(pid: int) -> dict[str, int]:
    """RSS in kB per mapping of /proc/PID/smaps, keyed by what it maps (a file, [heap],
    [stack], anon) and its start address. A mapping keeps its address for its life, so the
    same key at two moments is the same mapping (e.g. one glibc arena, one shm segment)."""
    rss: dict[str, int] = {}
    key = ""
    try:
        lines = Path(f"/proc/{pid}/smaps").read_text().splitlines()
    except OSError:
        return rss
    for line in lines:
        head = line.split(maxsplit=5)
        if len(head) >= 5 and "-" in head[0] and not head[0].endswith(":"):
            start, end = (int(a, 16) for a in head[0].split("-"))
            what = head[5] if len(head) == 6 else "[anon]"
            key = f"{what} @{start:x} ({(end - start) // 1024} kB mapped)"
        elif head and head[0] == "Rss:":
            rss[key] = rss.get(key, 0) + int(head[1])
    return rss


def growth(before: dict[str, int], after: dict[str, int]) -> dict[str, int]:
    """kB of RSS gained per mapping (lost: negative), over the mappings of both moments."""
    return {k: after.get(k, 0) - before.get(k, 0) for k in set(before) | set(after)}


def children_of(pid: int) -> list[int]:
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            found += [int(c) for c in (task / "children").read_text().split()]
    return found


def process_name(pid: int) -> str:
    """The node a child of the launcher runs, from its command line (`-m pushwatch agent X`)."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")
    except OSError:
        return f"pid {pid}"
    words = argv[argv.index("pushwatch") + 1 :] if "pushwatch" in argv else argv
    if words[:1] == ["agent"] and len(words) > 1:
        return words[1]
    if not words:
        return f"pid {pid}"
    return "recorder" if words[0] == "record" else words[0]


def find_team(launcher: subprocess.Popen[bytes], timeout_s: float = 30.0) -> list[Series]:
    """The launcher and its children, once every node is started. A child forked but not yet
    exec'd still shows the launcher's command line (`run`): it is not counted until it runs
    its node."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if launcher.poll() is not None:
            raise SystemExit(f"the run ended before it started (exit {launcher.returncode})")
        named = {pid: process_name(pid) for pid in children_of(launcher.pid)}
        if set(named.values()) >= NODES:
            team = [Series("launcher", launcher.pid)]
            return team + [Series(name, pid) for pid, name in sorted(named.items())]
        time.sleep(0.1)
    raise SystemExit(f"the run's processes did not all start within {timeout_s:.0f} s")


def slope_mb_per_min(points: list[tuple[float, float]]) -> float:
    """Least-squares slope of (seconds, MB), in MB per minute."""
    n = len(points)
    if n < 2:
        return float("nan")
    mean_t = sum(t for t, _ in points) / n
    mean_v = sum(v for _, v in points) / n
    var = sum((t - mean_t) ** 2 for t, _ in points)
    cov = sum((t - mean_t) * (v - mean_v) for t, v in points)
    return 60.0 * cov / var if var else float("nan")


def max_jump(samples: list[Sample]) -> tuple[float, float]:
    """The largest rise of RSS between two consecutive samples (MB) and when it was seen."""
    best, when = 0.0, float("nan")
    for a, b in itertools.pairwise(samples):
        if b.rss_mb - a.rss_mb > best:
            best, when = b.rss_mb - a.rss_mb, b.t_s
    return best, when


def sample(team: list[Series], t: float, explain_mb: float | None) -> None:
    for s in team:
        status = read_status(s.pid)
        if status is None:
            continue
        now = Sample(t, status["VmRSS"], status.get("RssAnon", 0.0), status.get("RssShmem", 0.0))
        rose = now.rss_mb - s.samples[-1].rss_mb if s.samples else 0.0
        s.samples.append(now)
        if explain_mb is None:
            continue
        smaps = read_smaps(s.pid)
        if s.smaps_last is not None and rose >= explain_mb:
            s.jumps.append((t, rose, growth(s.smaps_last, smaps)))
        s.smaps_last = smaps


@dataclass
class Soak:
    team: list[Series]
    verdict: str
    trace_dir: Path | None  # --tracemalloc: where each process wrote its snapshots


def run_env(args: argparse.Namespace, workdir: Path) -> dict[str, str]:
    env = dict(os.environ)
    if args.tracemalloc:
        (workdir / "trace").mkdir(exist_ok=True)
        path = [str(TRACE_HOOK), str(ROOT), *filter(None, [env.get("PYTHONPATH")])]
        env["PYTHONPATH"] = os.pathsep.join(path)
        env["PUSHWATCH_SOAK_TRACE"] = str(workdir / "trace")
        env["PUSHWATCH_SOAK_TRACE_PERIOD_S"] = str(args.interval_s * 6)
    return env


def soak(args: argparse.Namespace, workdir: Path) -> Soak:
    endpoint = free_loopback_endpoint()
    run_id = f"soak-{os.getpid()}"
    recording = workdir / "soak.mcap"
    spec = RunSpec(
        scenario=str(args.scenario),
        clock="realtime",
        rate=args.rate,
        record=True,
        recording_path=str(recording),
        run_id=run_id,
        listen=endpoint,
        progress=False,
        json_report=True,
    )
    env = run_env(args, workdir)
    log = (workdir / "run.log").open("wb")
    started = time.monotonic()
    launcher = subprocess.Popen(
        command(spec), cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=log,
        start_new_session=True,
    )  # fmt: skip
    baseline: subprocess.Popen[bytes] | None = None
    ended_early = False
    try:
        team = find_team(launcher)
        if not args.no_baseline:
            argv = [sys.executable, __file__, "--baseline-of", endpoint, run_id]
            baseline = subprocess.Popen(argv, cwd=ROOT, env=env, stderr=log, start_new_session=True)
            team.append(Series(BASELINE_NAME, baseline.pid))
        end, warmup_at = started + 60.0 * args.minutes, started + args.warmup_s
        while time.monotonic() < end:
            if launcher.poll() is not None:
                ended_early = True
                break
            now = time.monotonic()
            sample(team, now - started, args.explain_jumps)
            if args.smaps and now >= warmup_at and team[0].smaps_at_warmup is None:
                for s in team:
                    s.smaps_at_warmup = read_smaps(s.pid)
            time.sleep(max(0.0, args.interval_s - (time.monotonic() - now)))
        if args.smaps and not ended_early:
            for s in team:
                s.smaps_at_end = read_smaps(s.pid)
    finally:
        for proc in (launcher, baseline):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        out = launcher.communicate(timeout=60)[0]
        if baseline is not None:
            baseline.wait(timeout=10)
        log.close()
    trace_dir = workdir / "trace" if args.tracemalloc else None
    return Soak(team, verdict_of(out, recording, ended_early), trace_dir)


def verdict_of(out: bytes, recording: Path, ended_early: bool) -> str:
    """How the run ended, and what its recording holds (it must span the whole soak)."""
    from pushwatch.recording.inspect import recording_report

    try:
        report = last_report(out)
        how = report.reason if report.recording_error is None else report.recording_error
    except ReportError:
        how = "no report"
    if ended_early:
        how = f"THE RUN ENDED BEFORE THE SOAK: {how}"
    try:
        totals = recording_report(recording).totals
    except Exception as err:  # a recording that cannot be read is the finding, not a crash
        return f"{how}; the recording cannot be read: {err}"
    return (
        f"{how}; recorded {totals.messages} messages over {totals.duration_s:.0f} s, "
        f"{totals.missing} missing"
    )


def figures(s: Series, warmup_s: float) -> dict[str, float]:
    after = [x for x in s.samples if x.t_s >= warmup_s]
    jump, when = max_jump(s.samples)
    nan = float("nan")
    return {
        "start": s.samples[0].rss_mb if s.samples else nan,
        "warm": after[0].rss_mb if after else nan,
        "final": after[-1].rss_mb if after else nan,
        "slope": slope_mb_per_min([(x.t_s, x.rss_mb) for x in after]),
        "anon_slope": slope_mb_per_min([(x.t_s, x.anon_mb) for x in after]),
        "shmem": after[-1].shmem_mb if after else nan,
        "jump": jump,
        "jump_at": when,
    }


def print_table(result: Soak, args: argparse.Namespace) -> None:
    print(
        f"\nrealtime soak, rate {args.rate:g}, {args.minutes:g} min, warm-up {args.warmup_s:g} s, "
        f"a sample every {args.interval_s:g} s, {Path(args.scenario).name}"
        f"{', tracemalloc on' if args.tracemalloc else ''}\n{result.verdict}\n"
    )
    head = (
        f"{'process':<26}{'start':>7}{'warm':>7}{'final':>7}{'MB/min':>8}"
        f"{'anon MB/min':>12}{'shmem':>7}{'max jump':>9}{'at s':>6}"
    )
    print(f"{'':<26}{'RSS MB at':^21}{'after warm-up':^20}{'MB':>7}{'MB':>9}")
    print(head)
    print("-" * len(head))
    for s in result.team:
        f = figures(s, args.warmup_s)
        print(
            f"{s.name:<26}{f['start']:>7.1f}{f['warm']:>7.1f}{f['final']:>7.1f}"
            f"{f['slope']:>8.2f}{f['anon_slope']:>12.2f}{f['shmem']:>7.1f}"
            f"{f['jump']:>9.1f}{f['jump_at']:>6.0f}"
        )
    if args.smaps:
        for s in result.team:
            print_smaps_growth(s)
    for s in result.team:
        for t, rose, grew in s.jumps:
            print(f"\n{s.name}: +{rose:.1f} MB between two samples, at {t:.0f} s:")
            print_top(grew, s.smaps_last or {})
    if result.trace_dir is not None:
        for s in result.team:
            print_python_growth(s, result.trace_dir, args.warmup_s)


def print_smaps_growth(s: Series) -> None:
    if s.smaps_at_warmup is None or s.smaps_at_end is None:
        return
    grew = growth(s.smaps_at_warmup, s.smaps_at_end)
    print(
        f"\n{s.name}: RSS {sum(grew.values()) / 1024:+.2f} MB from warm-up to the end; "
        "mappings that grew most:"
    )
    print_top(grew, s.smaps_at_end)


def print_top(grew: dict[str, int], now: dict[str, int], top: int = 6) -> None:
    for key, kb in sorted(grew.items(), key=lambda kv: -kv[1])[:top]:
        if kb > 0:
            print(f"  {kb / 1024:+7.2f} MB  {key}  (now {now.get(key, 0) / 1024:.1f} MB)")


def print_python_growth(s: Series, folder: Path, warmup_s: float) -> None:
    """The Python lines whose allocations grew most between the first snapshot taken after
    warm-up and the last one, beside the RSS growth over the same span."""
    import tracemalloc

    snaps = sorted(folder.glob(f"{s.pid}-*.snap"))
    if not snaps:
        return
    # A snapshot is named by the process's age; the process started with the run (± 1 s).
    ages = [(int(p.stem.split("-")[1]), p) for p in snaps]
    warm = [(age, p) for age, p in ages if age >= warmup_s]
    if len(warm) < 2:
        return
    (age0, first), (age1, last) = warm[0], warm[-1]
    before, after = tracemalloc.Snapshot.load(str(first)), tracemalloc.Snapshot.load(str(last))
    diff = after.compare_to(before, "lineno")
    traced0 = sum(stat.size for stat in before.statistics("filename")) / 2**20
    traced1 = sum(stat.size for stat in after.statistics("filename")) / 2**20
    rss = {round(x.t_s): x.rss_mb for x in s.samples}
    rss0 = min(rss.items(), key=lambda kv: abs(kv[0] - age0))[1]
    rss1 = min(rss.items(), key=lambda kv: abs(kv[0] - age1))[1]
    per_min = 60.0 / (age1 - age0)
    print(
        f"\n{s.name}, {age0}–{age1} s: Python heap (traced) {traced0:.1f} -> {traced1:.1f} MB "
        f"({(traced1 - traced0) * per_min:+.2f} MB/min), RSS {rss0:.1f} -> {rss1:.1f} MB "
        f"({(rss1 - rss0) * per_min:+.2f} MB/min); Python lines that grew most:"
    )
    for stat in diff[:6]:
        if stat.size_diff > 0:
            frame = stat.traceback[0]
            where = f"{_short(frame.filename)}:{frame.lineno}"
            print(
                f"  {stat.size_diff / 1024:+9.1f} kB {stat.count_diff:+7d} blocks  {where}  "
                f"(now {stat.size / 1024:.1f} kB)"
            )


def _short(filename: str) -> str:
    for root in (str(ROOT) + os.sep, "site-packages" + os.sep):
        if root in filename:
            return filename.split(root, 1)[1]
    return filename


def write_csv(team: list[Series], path: Path) -> None:
    with path.open("w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["t_s", "process", "pid", "rss_mb", "rss_anon_mb", "rss_shmem_mb"])
        for s in team:
            for x in s.samples:
                out.writerow(
                    [f"{x.t_s:.1f}", s.name, s.pid, f"{x.rss_mb:.2f}", f"{x.anon_mb:.2f}",
                     f"{x.shmem_mb:.2f}"]
                )  # fmt: skip


# ----------------------------------------------------------------------------- the baseline


def run_baseline(endpoint: str, run_id: str) -> int:
    """A bare Zenoh client session on the run's router, through pushwatch's bus layer:
    subscribed to the run's every key, putting one small message per control tick, doing
    nothing else; until SIGINT/SIGTERM."""
    from pushwatch.bus.zenoh_bus import BusConfig, open_bus

    async def live() -> None:
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        received = [0]

        def count(_key: str, payload: bytes) -> None:
            received[0] += len(payload)

        with open_bus(BusConfig(connect=(endpoint,)), loop) as bus:
            bus.subscribe(f"pushwatch/{run_id}/**", count)
            key = f"soak-baseline/{run_id}/tick"
            while not stop.is_set():
                bus.put(key, BASELINE_PAYLOAD)
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), 1.0 / BASELINE_PUT_HZ)

    asyncio.run(live())
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=12.0, help="how long to soak")
    parser.add_argument("--warmup-s", type=float, default=120.0, help="left out of the slope")
    parser.add_argument("--interval-s", type=float, default=5.0, help="between samples")
    parser.add_argument("--rate", type=float, default=1.0, help="realtime rate")
    parser.add_argument("--scenario", default=str(SCENARIO), help="name or TOML file")
    parser.add_argument("--csv", type=Path, help="write every sample to this CSV file")
    parser.add_argument("--smaps", action="store_true", help="which mappings grew after warm-up")
    parser.add_argument(
        "--explain-jumps",
        type=float,
        metavar="MB",
        help="read smaps at every sample; for a rise of at least MB, show which mappings grew",
    )
    parser.add_argument(
        "--tracemalloc",
        action="store_true",
        help="trace every process's Python heap; show the lines that grew after warm-up",
    )
    parser.add_argument("--no-baseline", action="store_true", help="no bare Zenoh process")
    parser.add_argument("--keep", type=Path, help="keep the recording and logs in this folder")
    parser.add_argument(
        "--baseline-of", nargs=2, metavar=("ENDPOINT", "RUN_ID"), help=argparse.SUPPRESS
    )
    args = parser.parse_args()
    if args.baseline_of:
        return run_baseline(*args.baseline_of)
    if args.warmup_s >= 60.0 * args.minutes:
        parser.error("--warmup-s must be shorter than the soak")
    with tempfile.TemporaryDirectory() as tmp:
        workdir = args.keep or Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        result = soak(args, workdir)
        print_table(result, args)  # inside: the tracemalloc snapshots are in workdir
    if args.csv:
        write_csv(result.team, args.csv)
        print(f"\nsamples: {args.csv}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
