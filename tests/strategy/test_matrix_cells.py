"""The robustness matrix's cells that missed (issue 12), in closed loop (tests/harness).

Each world is the matrix's own (benchmarks/robustness_matrix.disturbed: the scenario with the
disturbance's table at its documented level), each seed the one that failed; the harness
equals the bus run (tests/integration/test_harness_equals_bus.py), so these are the matrix's
runs without the processes.
"""

from __future__ import annotations

import msgspec
import pytest

from agents.strategy.modes import Mode
from benchmarks.robustness_matrix import disturbed
from bus_schemas.scenario import Scenario, StrategyParams
from tests.harness.closed_loop import run

CLEARANCE_GOAL_M = StrategyParams().eta_margin_m - 0.02  # margin − 2 cm


def world(scenario: str, disturbance: str) -> Scenario:
    return msgspec.convert(disturbed(scenario, disturbance), Scenario)


@pytest.mark.parametrize("seed", [7, 8])
def test_gap_noisy_with_wheel_noise_passes_the_gap(seed: int) -> None:
    """Before: the wheel noise let the box drift 9 cm off the gap's centre while passing, a
    noisy cell closed the corridor by 1 mm, no correction turn was found (its sweep asked for
    the full η margin from a point already inside it), and the formation stalled in the gap
    for good (time limit)."""
    r = run(world("gap_noisy", "wheels"), seed, keep_trace=True)
    assert not any(mode == Mode.STALLED for _, mode, _ in r.trace)
    assert r.success and r.obstacle_collisions == 0 and r.wheel_limit_violations == 0
    assert r.sim_time_s < 60.0  # through the gap, not round it
    assert r.min_box_clearance_m >= CLEARANCE_GOAL_M
    assert r.mean_deviation_m <= 0.005


def test_target_behind_with_wheel_noise_seed_5_finishes_its_u_turn() -> None:
    """Before: in the > 180° tracking turn the box slid 0.25 m outward once the 3 s budget for
    re-centring against the turn was spent; at the far pusher's corner the box no longer
    turned with the pair (38° in 70 s): time limit. Now a box beyond the corner is re-centred
    whatever the budget (pusher.corner_offset_m)."""
    r = run(world("target_behind", "wheels"), 5)
    assert r.success and r.wheel_limit_violations == 0
    # 78.5 s when fixed; 93.9 s since the formation also holds 3 s for ground nobody had
    # scanned (Where the map is known): either way far from the 180 s limit it used to reach.
    assert r.sim_time_s < 120.0
