"""Issue 11, item 1: a network blip never ends the run.

Processes started by hand against `pushwatch router`; one process's link to the router passes
through a proxy that resets and refuses it for 0.5 s or 3 s mid-run (tests/harness/link_cut.py).
Whoever is cut keeps running and reconnects; nobody takes "I cannot see X" for "X has ended";
the box is delivered, with no collision, and every process ends at the verdict, exit 0.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bus_schemas.keys import PUSHERS, ROBOTS, SIMULATOR, WATCHER
from tests.integration.blips import CutRun, run_with_cut

PAPER_MEAN_DEVIATION_M = 0.0316  # paper_static, as tests/integration/test_run_paper.py
BACK_WITHIN_S = 1.0  # the link open again -> the process back in everyone's sight

CASES = [
    pytest.param(WATCHER, 0.5, "lockstep", id="watcher-0.5s"),
    pytest.param(WATCHER, 3.0, "lockstep", id="watcher-3s"),
    pytest.param("pusher_l", 3.0, "lockstep", id="pusher_l-3s"),
    pytest.param("pusher_r", 3.0, "lockstep", id="pusher_r-3s"),
    pytest.param(SIMULATOR, 3.0, "lockstep", id="sim-3s"),
    pytest.param("pusher_r", 3.0, "realtime", id="pusher_r-3s-realtime"),
]


def assert_delivered_through(run: CutRun, process: str) -> None:
    summary = run.summary
    assert summary is not None, run.logs
    assert summary.success and summary.reason == "box delivered to the truck", (summary, run.logs)
    assert summary.obstacle_collisions == 0 and summary.wheel_limit_violations == 0
    assert summary.mean_deviation_m <= PAPER_MEAN_DEVIATION_M, summary
    # The cut process lived through it: running when it was back, and it ended at the verdict.
    assert run.running_when_back is True, run.logs
    assert run.codes == dict.fromkeys(run.codes, 0), (run.codes, run.logs)
    assert run.back_after_s is not None and run.back_after_s < BACK_WITHIN_S, run.back_after_s
    log = run.logs
    assert f"pushwatch {process}: link to the router lost; reconnecting" in log
    assert f"pushwatch {process}: link to the router back after" in log


@pytest.mark.parametrize(("process", "cut_s", "clock"), CASES)
def test_a_cut_link_comes_back_and_the_box_is_delivered(
    process: str, cut_s: float, clock: str, run_id: str, tmp_path: Path
) -> None:
    sim_args = () if clock == "lockstep" else ("--clock", "realtime", "--rate", "4")
    run = run_with_cut(tmp_path, run_id, process, cut_s, sim_args=sim_args)
    assert_delivered_through(run, process)
    summary = run.summary
    assert summary is not None
    # Out of sight is not ended: the simulator saw it go and come back, and (lockstep) waited
    # for it within the deadline, which did not trip (3 s is well inside 10 s).
    assert "lockstep_deadline" not in run.kinds(SIMULATOR)
    assert summary.deterministic is False  # the path depended on when the cut came and went
    lost = [e.detail.split()[0] for e in run.events if e.kind == "process_lost"]
    back = [e.detail.split()[0] for e in run.events if e.kind == "process_back"]
    cut_agents = set(ROBOTS) if process == SIMULATOR else {process}
    assert set(lost) == set(back) == cut_agents, (lost, back)
    # A blip is not a restart: whoever reads the cut agent's messages saw its numbers go on.
    readers = {WATCHER: PUSHERS, "pusher_l": ("pusher_r",), "pusher_r": ("pusher_l",)}
    for reader in readers.get(process, ()):
        told = [e.kind for e in run.events if e.source == reader and e.detail.startswith(process)]
        assert "peer_reconnected" in told and "peer_restarted" not in told, told
