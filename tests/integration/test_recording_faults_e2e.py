"""Issue 11 (3-5) over real processes: the recorder ends when the run is lost, a full disk
stops the recording and not the run, an unusable path is refused before anything starts."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import PUSHERS, SIMULATOR, WATCHER, RunKeys, topic_of
from pushwatch.bus.zenoh_bus import BusConfig, open_bus
from pushwatch.nodes.recorder import DEFAULT_LOST_TIMEOUT_S
from pushwatch.recording import RecordingError, is_indexed, iter_messages
from tests.deploy.procs import Proc, Processes
from tests.integration.runs import processes_mentioning, pushwatch, run, spec_for, wait_until_gone

BOUND_S = 3.0  # a short --lost-timeout-s, where the test is about the mechanism, not the default
# How much later than the bound the recorder may end: its check runs every 0.5 s, then it
# finishes the file and closes its session (on a loaded machine, up to ~2 s more).
LATE_S = 3.0


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[Processes]:
    group = Processes(tmp_path / "logs")
    try:
        yield group
    finally:
        group.stop_all()


def start_run_by_hand(
    procs: Processes, run_id: str, endpoint: str, path: Path, *recorder_args: str
) -> dict[str, Proc]:
    """The recorder, a realtime simulator (long enough to be killed mid-run), three agents."""
    bus = ["--run-id", run_id, "--connect", endpoint]
    team = {
        "recorder": procs.pushwatch("recorder", "record", str(path), *bus, *recorder_args),
        "sim": procs.pushwatch(
            "sim", "sim", "paper_static", *bus, "--wait-for", "recorder", "--clock", "realtime"
        ),
    }
    for robot in (WATCHER, *PUSHERS):
        team[robot] = procs.pushwatch(robot, "agent", robot, "paper_static", *bus)
    return team


def wait_for_ticks(path: Path, run_id: str, procs: Processes, timeout_s: float = 60.0) -> None:
    """Until the (unfinished) recording holds a few of the simulator's clock ticks."""
    clock = topic_of(RunKeys(run_id).clock)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if sum(1 for _ in iter_messages(path, keys=[clock])) >= 5:
                return
        except RecordingError:
            pass  # not there yet, or caught mid-write
        time.sleep(0.2)
    raise AssertionError(f"no ticks recorded in {timeout_s} s\n{procs.report()}")


def ends_within(proc: Proc, procs: Processes, timeout_s: float) -> tuple[int, float]:
    started = time.monotonic()
    code = procs.wait([proc], timeout_s)[proc.name]
    return code, time.monotonic() - started


def one_line_of(proc: Proc) -> str:
    lines = [ln for ln in proc.output(100_000).splitlines() if ln.startswith("pushwatch record")]
    assert len(lines) == 1, proc.output()
    assert "Traceback" not in proc.output(100_000)
    return lines[0]


def test_the_recorder_ends_when_the_simulator_is_killed(
    procs: Processes, router: str, run_id: str, tmp_path: Path
) -> None:
    path = tmp_path / "killed-sim.mcap"
    team = start_run_by_hand(procs, run_id, router, path)  # the default bound
    wait_for_ticks(path, run_id, procs)
    team["sim"].popen.send_signal(signal.SIGKILL)
    code, took = ends_within(team["recorder"], procs, DEFAULT_LOST_TIMEOUT_S + LATE_S)
    assert code == 1, procs.report()
    assert DEFAULT_LOST_TIMEOUT_S - 0.5 <= took <= DEFAULT_LOST_TIMEOUT_S + LATE_S
    line = one_line_of(team["recorder"])
    assert f"{path}: finished, " in line and "the simulator has been gone for 1" in line
    assert is_indexed(path)
    assert sum(1 for _ in iter_messages(path, keys=[topic_of(RunKeys(run_id).clock)])) >= 5


def test_the_recorder_ends_when_the_router_stops(
    procs: Processes, endpoint: str, run_id: str, tmp_path: Path
) -> None:
    router = procs.pushwatch("router", "router", "--listen", endpoint)
    procs.wait_for_output(router, "listening")
    path = tmp_path / "no-router.mcap"
    team = start_run_by_hand(procs, run_id, endpoint, path, "--lost-timeout-s", str(BOUND_S))
    wait_for_ticks(path, run_id, procs)
    router.popen.send_signal(signal.SIGTERM)
    procs.wait([router], 10)
    code, took = ends_within(team["recorder"], procs, BOUND_S + LATE_S)
    assert code == 1, procs.report()
    assert BOUND_S - 0.5 <= took <= BOUND_S + LATE_S
    assert "the router has been unreachable for 3" in one_line_of(team["recorder"])
    assert is_indexed(path)


async def _absent_for_a_while(router: str, run_id: str, away_s: float) -> None:
    """A stand-in simulator: its token, gone for ``away_s``, back, then the run's summary."""
    keys = RunKeys(run_id)
    loop = asyncio.get_running_loop()
    with open_bus(BusConfig(connect=(router,)), loop) as first:
        alive = asyncio.Event()
        first.watch_alive(keys.alive("recorder"), lambda _k, up: alive.set() if up else None)
        first.declare_alive(keys.alive(SIMULATOR))
        await asyncio.wait_for(alive.wait(), 30)
        await asyncio.sleep(0.5)
    await asyncio.sleep(away_s)  # the first session closed: its token is gone
    with open_bus(BusConfig(connect=(router,)), loop) as second:
        second.declare_alive(keys.alive(SIMULATOR))
        await asyncio.sleep(BOUND_S + 1.0)  # past the bound since the token first went
        header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
        summary = m.RunSummary(
            header=header, success=True, reason="test", scenario="t", sim_time_s=0.0,
            final_distance_m=0.0, mean_deviation_m=0.0, max_deviation_m=0.0,
            obstacle_collisions=0, wheel_limit_violations=0, ticks=0, seed=0, clock="lockstep",
            deterministic=True,
        )  # fmt: skip
        second.put(keys.summary, codec.encode(summary))
        await asyncio.sleep(0.5)


def test_a_simulator_away_for_less_than_the_bound_ends_nothing(
    procs: Processes, router: str, run_id: str, tmp_path: Path
) -> None:
    path = tmp_path / "blip.mcap"
    bus = ["--run-id", run_id, "--connect", router, "--lost-timeout-s", str(BOUND_S)]
    recorder = procs.pushwatch("recorder", "record", str(path), *bus)
    asyncio.run(_absent_for_a_while(router, run_id, away_s=BOUND_S / 2))
    code, _ = ends_within(recorder, procs, 10)
    assert code == 0, procs.report()
    assert one_line_of(recorder) == f"pushwatch record: {path}: finished, 1 message; the run ended"


@pytest.mark.parametrize(
    "where",
    ["{tmp}", "{tmp}/sub/", "/proc/pushwatch-test.mcap", "{tmp}/file/x.mcap", "/dev/full"],
)
def test_an_unusable_path_is_refused_before_anything_starts(
    where: str, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    (tmp_path / "file").write_text("a file, not a directory")
    path = where.format(tmp=tmp_path)
    spec = spec_for("paper_static", run_id, endpoint, recording_path=path)
    started = time.monotonic()
    result = run(spec, timeout_s=60)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith(f"pushwatch run: {path}: ") and result.stdout == ""
    assert processes_mentioning(run_id) == []  # nothing was started
    assert time.monotonic() - started < 30
    alone = pushwatch("record", path, "--run-id", run_id, "--connect", endpoint, timeout_s=60)
    assert alone.returncode == 2
    assert alone.stderr.strip().splitlines() == [result.stderr.strip().replace(" run:", " record:")]


@pytest.fixture
def small_disk() -> Iterator[Path]:
    """A 400 KiB file system: about half of what paper_static records (~760 kB)."""
    folder = Path(tempfile.mkdtemp(prefix="pushwatch-full-"))
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(folder)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    if mounted.returncode != 0:
        folder.rmdir()
        pytest.skip(f"cannot mount a small tmpfs: {mounted.stderr.strip() or mounted.returncode}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)
        os.rmdir(folder)


def test_a_full_disk_stops_the_recording_not_the_run(
    small_disk: Path, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    path = small_disk / "full.mcap"
    result = run(spec_for("paper_static", run_id, endpoint, recording_path=str(path)))
    assert wait_until_gone(run_id) == []
    assert result.returncode == 3, result.stderr[-3000:]
    report = result.summary
    assert report.success and report.reason == "box delivered to the truck"  # the run went on
    assert report.recording == str(path)
    assert report.recording_error is not None
    assert report.recording_error.startswith("No space left on device (ENOSPC)")
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    summary_row = [ln for ln in lines if ln.startswith("recording ")]  # the human summary's
    assert len(summary_row) == 1 and "FAILED: No space left" in summary_row[0]
    about_it = [ln for ln in lines if "No space left" in ln and ln not in summary_row]
    assert about_it == [
        f"pushwatch record: {path}: recording failed: No space left on device (ENOSPC); the "
        f"file is readable up to its last complete chunk (`pushwatch recover {path}` rebuilds it)"
    ]
    assert "RECORDING FAILED" in result.stderr  # the summary's headline (stdout is the JSON)
    # What is on the small disk is a prefix of the run that `recover` makes whole.
    fixed = tmp_path / "fixed.mcap"
    recovered = pushwatch("recover", str(path), "-o", str(fixed))
    # Where the disk ran out decides what was cut: a chunk (data lost: exit 3) or only the
    # index after a complete chunk (exit 0). Chunks close on an idle timer, so either can be.
    said = recovered.stdout + recovered.stderr
    assert recovered.returncode in (0, 3), said
    assert ("dropped a partial" in said) == (recovered.returncode == 3), said
    truth = topic_of(RunKeys(run_id).truth)
    ticks = [
        codec.decode(m.GroundTruth, r.payload).header.tick
        for r in iter_messages(fixed, keys=[truth])
    ]
    assert ticks == list(range(len(ticks))) and 50 < len(ticks) < 450
