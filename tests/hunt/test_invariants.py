"""Invariants: a run's report in, the named violations out."""

from __future__ import annotations

import math

import msgspec

from pushwatch.hunt.invariants import violations
from pushwatch.hunt.space import Invariants
from pushwatch.launch.report import RunReport

FINE = RunReport(
    success=True, reason="box delivered to the truck", sim_time_s=45.0, wall_time_s=1.0,
    final_distance_m=0.98, mean_deviation_m=0.001, max_deviation_m=0.004,
    obstacle_collisions=0, wheel_limit_violations=0, seed=0, clock="lockstep",
    scenario="paper_static", ticks=450, deterministic=True, run_id="r",
    min_clearance_m=0.26, max_drive_without_box_m=0.0,
)  # fmt: skip
SURVIVE = Invariants(delivered=True, max_drive_without_box_m=1.0, min_box_clearance_m=0.05)


def names(
    report: RunReport | None, limits: Invariants = SURVIVE, error: str | None = None
) -> list[str]:
    return [v.name for v in violations(report, error, limits)]


def test_a_delivered_safe_run_breaks_nothing() -> None:
    assert names(FINE) == []


def test_each_invariant_is_named_gravest_first() -> None:
    bad = msgspec.structs.replace(
        FINE, success=False, reason="time limit reached", obstacle_collisions=2,
        wheel_limit_violations=1, max_drive_without_box_m=3.2, min_clearance_m=0.0,
        deterministic=False,
    )  # fmt: skip
    assert names(bad) == [
        "collisions", "wheel_limits", "drove_without_box", "box_clearance", "deterministic",
        "delivered",
    ]  # fmt: skip


def test_liveness_only_where_the_space_asks_for_it() -> None:
    late = msgspec.structs.replace(FINE, success=False, reason="time limit reached")
    assert names(late) == ["delivered"]
    assert names(late, Invariants(delivered=False)) == []


def test_no_verdict_and_nan_are_violations() -> None:
    assert names(None, error="exit None: timed out") == ["verdict"]
    crashed = msgspec.structs.replace(FINE, success=False, reason="process ended", ticks=None)
    assert names(crashed) == ["verdict"]
    diverged = msgspec.structs.replace(FINE, success=False, reason="physics diverged at tick 3: x")
    assert names(diverged) == ["finite", "delivered"]
    nan = msgspec.structs.replace(FINE, mean_deviation_m=math.nan)
    assert names(nan) == ["finite"]


def test_within_the_limits_is_fine() -> None:
    near = msgspec.structs.replace(FINE, max_drive_without_box_m=0.9, min_clearance_m=0.06)
    assert names(near) == []
    assert names(msgspec.structs.replace(FINE, min_clearance_m=None)) == []  # no obstacles


def test_a_formation_that_fell_apart_is_named_where_the_space_bounds_it() -> None:
    abandoned = msgspec.structs.replace(FINE, mean_deviation_m=0.46)  # delivered by two of three
    assert names(abandoned) == []  # not bounded: delivered is all the space asks
    bounded = msgspec.structs.replace(SURVIVE, max_mean_deviation_m=0.1)
    assert names(abandoned, bounded) == ["formation"]
    assert names(msgspec.structs.replace(FINE, mean_deviation_m=0.1), bounded) == []
    late = msgspec.structs.replace(abandoned, success=False, reason="time limit reached")
    assert names(late, bounded) == ["delivered", "formation"]
