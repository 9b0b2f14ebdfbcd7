"""A formation the progress watchdog stalled for good ends the run (issue 12), over the bus.

Before, only a degraded team's stop for good ended a run early: a watchdog stall idled to the
time limit (180 s of simulated standing still), the report said "time limit reached". Now each
pusher announces ``stalled_for_good`` once its stall has stood FINAL_STOP_S, and the simulator
ends the run on it with the stall's reason (pushwatch/nodes/sim_stops.py): exit 1.
"""

from __future__ import annotations

from pathlib import Path

from agents.strategy.degraded import FINAL_STOP_S
from tests.integration.runs import run, spec_for, wait_until_gone

DEAD_END = Path(__file__).parent / "stall_worlds" / "dead_end.toml"


def test_a_formation_stalled_for_good_ends_the_run_with_its_reason(
    run_id: str, endpoint: str
) -> None:
    spec = spec_for(str(DEAD_END), run_id, endpoint, placement="composed", record=False)
    result = run(spec)
    assert wait_until_gone(run_id) == []
    assert result.returncode == 1, result.stderr[-3000:]
    report = result.summary
    assert report.success is False
    assert report.stall is not None
    assert report.reason == f"the formation stalled for good: {report.stall.reason}"
    # Ended once the stall had stood FINAL_STOP_S (its first tick counts), long before the
    # 180 s limit.
    stood_s = report.sim_time_s - report.stall.sim_time_s
    assert FINAL_STOP_S - 0.15 <= stood_s <= FINAL_STOP_S + 0.5, stood_s
    assert report.obstacle_collisions == 0 and report.wheel_limit_violations == 0
