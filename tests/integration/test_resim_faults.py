"""`pushwatch resim` of runs whose fault plan killed robots: the kills shape the fresh world.

The simulator holds a killed robot still from the kill's tick on (its last command may still
be fresh) and takes the body of one lost for good out of the world once a spare holds its
role. A re-simulation that only replays the commands drove the dead robot on for the
commands' timeout and left the carried-off body in the box's way: these recordings
diverged at the kill's tick (0.2 m for the watcher; 11 m once a spare took a pusher's role).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.integration.runs import pushwatch, run, spec_for, wait_until_gone


@pytest.mark.parametrize(
    ("scenario", "plan"),
    [
        ("paper_static", "watcher_killed"),  # killed for good, nobody takes over
        ("paper_static", "pusher_restart"),  # killed, then restarted: it drives again
        ("paper_static_spare", "spare_takes_pusher"),  # killed, and carried off
    ],
)
def test_resim_reproduces_a_run_with_kills_exactly(
    scenario: str, plan: str, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    recording = tmp_path / f"{plan}.mcap"
    spec = spec_for(
        scenario, run_id, endpoint, placement="composed", faults=plan, recording_path=str(recording)
    )
    result = run(spec)
    ticks = result.summary.ticks
    assert ticks is not None and ticks > 150, result.stderr[-3000:]  # the kill at 15 s came
    assert wait_until_gone(run_id) == []
    resim = pushwatch("resim", str(recording), "--json")
    report = json.loads(resim.stdout)
    assert report["identical"] is True, report
    assert report["max_position_error_m"] == 0.0
    assert report["ticks_compared"] == ticks + 1
    assert resim.returncode == 0
