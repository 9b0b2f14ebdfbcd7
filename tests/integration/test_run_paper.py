"""The product's spine: the paper's scenarios as four OS processes over a real Zenoh bus."""

from __future__ import annotations

import asyncio
import subprocess
import time
from collections import defaultdict
from typing import Any

import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from pushwatch.bus.zenoh_bus import BusConfig, BusError, open_bus
from pushwatch.launch.report import RunReport, last_report
from pushwatch.launch.spec import RunSpec, command
from tests.integration.runs import (
    RunResult,
    at_tick,
    children_of,
    cmdline,
    figures,
    run,
    spec_for,
    wait_until_gone,
)

PAPER_MEAN_DEVIATION_M = {"paper_static": 0.0316, "paper_dynamic": 0.0211}
VOLATILE = {
    "wall_time_s", "real_time_factor", "run_id", "startup_s", "peak_rss_mb", "cpu_s", "recording",
    "ticks_per_s", "stepping_s", "rejected_messages",
}  # fmt: skip


def run_json(scenario: str, run_id: str, endpoint: str, **fields: Any) -> RunResult:
    result = run(spec_for(scenario, run_id, endpoint, record=False, **fields))
    assert result.returncode == 0, result.stderr[-3000:]
    assert wait_until_gone(run_id) == [], "processes outlived the run"
    return result


def assert_paper_figures(scenario: str, summary: RunReport) -> None:
    assert summary.success is True, summary
    assert summary.obstacle_collisions == 0
    assert summary.wheel_limit_violations == 0
    distance = summary.final_distance_m
    assert isinstance(distance, float) and distance <= 1.0
    mean_dev = summary.mean_deviation_m
    assert isinstance(mean_dev, float) and mean_dev <= PAPER_MEAN_DEVIATION_M[scenario]


@pytest.mark.parametrize("scenario", ["paper_static", "paper_dynamic"])
def test_paper_scenario_lockstep_meets_the_papers_figures(
    scenario: str, run_id: str, endpoint: str
) -> None:
    result = run_json(scenario, run_id, endpoint)
    summary = result.summary
    assert_paper_figures(scenario, summary)
    assert summary.clock == "lockstep" and summary.deterministic is True
    expected_keys = {
        "success", "reason", "sim_time_s", "wall_time_s", "final_distance_m", "mean_deviation_m",
        "max_deviation_m", "obstacle_collisions", "wheel_limit_violations", "seed", "clock",
    }  # fmt: skip
    assert expected_keys <= set(result.printed_keys())  # as printed, not as decoded
    # The launcher heard the run from its first tick (it once missed the start without a
    # recorder to wait for, and reported no start-up, stepping or real-time factor).
    assert summary.startup_s is not None and summary.stepping_s is not None
    assert summary.real_time_factor is not None and summary.real_time_factor > 1.0


@pytest.mark.parametrize("scenario", ["paper_static", "paper_dynamic"])
def test_paper_scenario_realtime(scenario: str, run_id: str, endpoint: str) -> None:
    # Paced to the wall clock at 4x so the suite stays short; agents act on the latest data.
    summary = run_json(scenario, run_id, endpoint, clock="realtime", rate=4.0).summary
    assert_paper_figures(scenario, summary)
    assert summary.clock == "realtime"
    sim_time = summary.sim_time_s
    wall_time = summary.wall_time_s
    assert isinstance(sim_time, float) and isinstance(wall_time, float)
    assert wall_time >= sim_time / 4 * 0.95  # it really was paced, not run flat out


def test_two_lockstep_runs_with_the_same_seed_agree(endpoint: str, run_id: str) -> None:
    from tests.conftest import free_port

    first = run_json("paper_static", run_id + "a", endpoint, seed=7).summary
    second = run_json("paper_static", run_id + "b", f"tcp/127.0.0.1:{free_port()}", seed=7).summary
    assert figures(first, VOLATILE) == figures(second, VOLATILE)


def test_the_run_is_four_processes_talking_over_zenoh(endpoint: str, run_id: str) -> None:
    """A plain Zenoh subscriber sees every process's traffic; the processes are distinct PIDs."""
    launcher = subprocess.Popen(
        command(spec_for("paper_static", run_id, endpoint, record=False)),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        senders, kids = asyncio.run(_observe(endpoint, run_id, launcher.pid))
        _, err = launcher.communicate(timeout=240)
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.communicate()
    assert launcher.returncode == 0, err[-3000:]
    roles = {" ".join(argv[3:5]) for argv in kids.values()}
    assert {"sim paper_static", "agent watcher", "agent pusher_l", "agent pusher_r"} <= roles
    assert len(kids) >= 4 and launcher.pid not in kids
    assert {"sim", "watcher", "pusher_l", "pusher_r"} <= senders.keys()
    # every robot's commands and the shared perception crossed the bus
    assert senders["watcher"] >= {"agent/watcher/cmd", "agent/watcher/perception"}
    for pusher in ("pusher_l", "pusher_r"):
        assert senders[pusher] >= {f"agent/{pusher}/cmd", f"agent/{pusher}/state"}
    assert senders["sim"] >= {"sim/clock", "sim/pusher_l/box", "sim/watcher/lidar", "truth/state"}
    assert wait_until_gone(run_id) == []


async def _observe(
    endpoint: str, run_id: str, launcher_pid: int
) -> tuple[dict[str, set[str]], dict[int, list[str]]]:
    senders: dict[str, set[str]] = defaultdict(set)
    prefix = f"pushwatch/{run_id}/"

    def on_sample(key: str, payload: bytes) -> None:
        kind = codec.type_for_key(key)
        if kind is not None:
            msg = codec.decode(kind, payload)
            assert isinstance(msg, m.Message)
            senders[msg.header.sender].add(key.removeprefix(prefix))

    loop = asyncio.get_running_loop()
    deadline = time.monotonic() + 30
    while True:  # the launcher's router needs a moment to come up
        try:
            with open_bus(BusConfig(connect=(endpoint,)), loop) as bus:
                bus.subscribe(prefix + "**", on_sample)
                kids: dict[int, list[str]] = {}
                while len(senders) < 4 or len(kids) < 4:
                    for pid in children_of(launcher_pid):  # read while they run
                        argv = cmdline(pid)
                        if argv:
                            kids[pid] = argv
                    await asyncio.sleep(0.05)
                    if time.monotonic() > deadline:
                        raise AssertionError(f"saw only {dict(senders)} and children {kids}")
                return dict(senders), kids
        except BusError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.1)


def test_ctrl_c_stops_everything_and_says_how_far_the_run_got(endpoint: str, run_id: str) -> None:
    import signal

    spec = spec_for("paper_static", run_id, endpoint, record=False, clock="realtime", rate=4.0)
    launcher = subprocess.Popen(
        command(spec), stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
    )
    try:
        at, seen = asyncio.run(
            at_tick(endpoint, run_id, launcher, 20, lambda: launcher.send_signal(signal.SIGINT))
        )
        out, _ = launcher.communicate(timeout=30)
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.communicate()
    assert launcher.returncode == 130  # as a shell reports a command ended by Ctrl-C
    assert wait_until_gone(run_id) == []
    assert '"success": false' in out.strip().splitlines()[-1]  # the line as users grep it
    report = last_report(out)
    assert report.success is False and report.reason == "interrupted"
    # The simulated time reached: that of the newest clock tick, as a listener heard it too.
    assert at * 0.1 <= report.sim_time_s <= max(seen) * 0.1 + 1e-9
    assert report.unplanned_exits == []


def test_a_bad_scenario_is_one_line_and_exit_2(tmp_path: object) -> None:
    from pathlib import Path

    bad = Path(str(tmp_path)) / "bad.toml"
    bad.write_text('name = "bad"\n[truck]\nx_m = "five"\ny_m = 1.0\n[robots]\n')
    result = run(RunSpec(scenario=str(bad), json_report=True))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.toml" in lines[0] and "$.truck.x_m" in lines[0]
    unknown = run(RunSpec(scenario="no_such_scenario"))
    assert unknown.returncode == 2 and "unknown scenario" in unknown.stderr
