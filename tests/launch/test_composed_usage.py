"""A composed run's figures are its own, also on a warm worker that ran others before it."""

from __future__ import annotations

import time
from typing import cast

from pushwatch.bus.zenoh_bus import SharedSession
from pushwatch.launch.composed import COMPOSED, NodeTeam


def _burn(seconds: float) -> None:
    end = time.process_time() + seconds
    while time.process_time() < end:
        pass


def test_a_runs_cpu_leaves_out_what_the_process_spent_before_it() -> None:
    _burn(0.3)  # an earlier run on this warm worker
    team = NodeTeam(cast(SharedSession, None))
    _burn(0.1)
    cpu = team.cpu_s()[COMPOSED]
    assert cpu is not None and 0.1 <= cpu < 0.3
