"""Issue 12: a 12 m wall across paper_static's route, a way round at one end (harness, noise).

Both ends are delivered. The history of the second case, and why it now passes:

The way round at the right end — the end the watcher's search passes (the wall hides the
truck, so it drives +x until it sees the truck past that end, and maps the wall's right part
on its way to the truck) — is delivered. With the way round at the left end the team drives
into the wall's left part, which nobody mapped: the watcher searched along +x, saw the truck
past the far right end and went to it round that end; the wall's near-left part never came
within its 5 m lidar. The pushers know obstacles from the watcher's map only (constraint 1),
so Eq. (10) sees a clear corridor, the box meets the wall (1 contact, clearance 0.0), and the
tracking leg's watchdog stops the team in track_turn_l after its 62 s bound. Not a decision of
the formation's: what was missing was knowing where the map is known. The perception now
carries the ground the lidar covered (agents/strategy/coverage.py); the formation holds in
WAIT_SCAN rather than drive into ground nobody scanned, and the watcher scouts the formation's
corridor, and the way to the truck, before the truck (agents/strategy/scouting.py): it maps
the wall's left part from in front of it, and the formation goes round the left end.
"""

from __future__ import annotations

import pytest

from tests.harness.closed_loop import MODERATE_NOISE, run
from tests.harness.worlds import long_wall_scenario

SEEDS = (0, 1, 2)


@pytest.mark.parametrize("seed", SEEDS)
def test_a_long_wall_is_passed_round_the_end_the_watcher_mapped(seed: int) -> None:
    result = run(long_wall_scenario("right"), seed, noise=MODERATE_NOISE)
    assert result.success, result.row()
    assert result.obstacle_collisions == 0 and result.wheel_limit_violations == 0
    assert result.min_box_clearance_m > 0.2


@pytest.mark.parametrize("seed", SEEDS)
def test_a_long_wall_is_passed_round_the_end_the_watcher_did_not_map(seed: int) -> None:
    result = run(long_wall_scenario("left"), seed, noise=MODERATE_NOISE)
    assert result.success, result.row()
    assert result.obstacle_collisions == 0 and result.wheel_limit_violations == 0
    assert result.min_box_clearance_m > 0.2
