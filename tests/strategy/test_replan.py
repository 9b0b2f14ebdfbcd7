"""Issue 12: no mode without progress, margins that hold under noise, tighter detours.

The worlds are built in code (tests/harness/worlds.py): a passage between two obstacles
across the route, at widths relative to the 1.6 m box (2.0 m is the box plus twice the 0.2 m
η margin), with noisy_static's sensor noise (tests/harness/closed_loop.MODERATE_NOISE).
"""

from __future__ import annotations

import math

import msgspec
import pytest

from agents.strategy.formation import (
    SLOWEST_FRACTION,
    Avoidance,
    FormationState,
    WatchLimits,
    formation_step,
)
from agents.strategy.geometry import Point, Pose
from agents.strategy.mapping import PerceptionView
from agents.strategy.modes import Mode
from agents.strategy.pusher import MAX_SLOW
from agents.strategy.wheels import Turn
from tests.harness.closed_loop import MODERATE_NOISE, run
from tests.harness.worlds import gap_scenario
from tests.strategy.conftest import BOX, PARAMS, ROBOT, SPACING, pushers_at, view

FAR = Point(x_m=30.0, y_m=0.0)


def test_watch_limits_follow_from_the_speeds_and_the_turn_radius() -> None:
    """v_min = 0.4 m/s · 0.5 · 3/(3 + 0.6 + 0.15) = 0.16 m/s: stall 0.5 m / v_min = 3.125 s,
    tracking (π·3 + 0.5) / v_min = 62.0 s, at 10 Hz."""
    assert SLOWEST_FRACTION == MAX_SLOW
    limits = WatchLimits.of(ROBOT, 3.0, SPACING, 0.1)
    assert limits.stall_steps == 32
    assert limits.track_steps == math.ceil((math.pi * 3.0 + 0.5) / 0.16 / 0.1)
    assert WatchLimits.of(ROBOT, 3.0, SPACING, 0.05).stall_steps == 63  # ticks, not seconds


def test_the_tracking_bound_is_half_a_tracking_turn() -> None:
    """Tracking turns at R_t = 3.5 m: v_min = 0.2 · 3.5/4.25 m/s, half a turn π·3.5 m; the
    stall bound (avoidance legs) stays at the avoidance radius."""
    limits = WatchLimits.of(ROBOT, 3.0, SPACING, 0.1, 3.5)
    v_min = 0.4 * 0.5 * 3.5 / (3.5 + 0.6 + 0.15)
    assert limits.track_steps == math.ceil((math.pi * 3.5 + 0.5) / v_min / 0.1)
    assert limits.stall_steps == WatchLimits.of(ROBOT, 3.0, SPACING, 0.1).stall_steps


def _pinned_turn(replanned: bool) -> list[FormationState]:
    """An avoidance turn whose formation does not move (pinned): the same poses every step."""
    p = Point(x_m=9.0, y_m=3.0)  # a point the turn never reaches, abeam never
    av = Avoidance(Turn.LEFT, Point(x_m=9.0, y_m=-0.5), frozenset({p}), replanned=replanned)
    s = FormationState(Mode.AVOID_TURN_L, Mode.AVOID_TURN_L, SPACING, avoidance=av)
    left, right = pushers_at(0.0, 0.0)
    states = []
    for _ in range(100):
        s = formation_step(s, left, right, view(FAR, p), PARAMS, ROBOT, BOX)
        states.append(s)
    return states


def test_a_pinned_avoidance_turn_tries_the_other_side_then_stops_saying_why() -> None:
    limit = WatchLimits.of(ROBOT, 3.0, SPACING, 0.1).stall_steps
    states = _pinned_turn(replanned=False)
    modes = [s.mode for s in states]
    flip = modes.index(Mode.AVOID_TURN_R)
    assert all(m is Mode.AVOID_TURN_L for m in modes[:flip])
    assert flip == limit + 1  # the first step past the bound
    flipped = states[flip].avoidance
    assert flipped is not None and flipped.replanned
    stalled = modes.index(Mode.STALLED)
    assert stalled == flip + limit + 2
    assert "no progress" in states[stalled].stall_reason
    assert all(m is Mode.STALLED for m in modes[stalled:])  # for good


def test_a_stalled_formation_stays_stalled_through_a_fail_safe_stop() -> None:
    s = _pinned_turn(replanned=True)[-1]
    assert s.mode is Mode.STALLED
    left, right = pushers_at(0.0, 0.0)
    stopped = formation_step(s, left, right, None, PARAMS, ROBOT, BOX)
    assert stopped.mode is Mode.STOP
    resumed = formation_step(stopped, left, right, view(FAR), PARAMS, ROBOT, BOX)
    assert resumed.mode is Mode.STALLED and resumed.stall_reason == s.stall_reason


def test_halted_steps_do_not_count_as_no_progress() -> None:
    p = Point(x_m=9.0, y_m=3.0)
    av = Avoidance(Turn.LEFT, Point(x_m=9.0, y_m=-0.5), frozenset({p}))
    s = FormationState(Mode.AVOID_TURN_L, Mode.AVOID_TURN_L, SPACING, avoidance=av)
    left, right = pushers_at(0.0, 0.0)
    s = formation_step(s, left, right, view(FAR, p), PARAMS, ROBOT, BOX)
    for _ in range(200):  # perception lost: STOP, the watchdog frozen
        s = formation_step(s, left, right, None, PARAMS, ROBOT, BOX)
    assert s.mode is Mode.STOP and s.progress is not None and s.progress.stalled_steps == 0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_gap_wider_than_box_plus_margins_is_passed_under_noise(seed: int) -> None:
    """2.4 m: 0.4 m each side. Before issue 12, 3 seeds of 1-5 turned into an obstacle and
    stayed in avoid_turn_l to the time limit; the others went round the whole obstacle."""
    r = run(gap_scenario(2.4), seed, noise=MODERATE_NOISE)
    assert r.success and r.obstacle_collisions == 0
    assert r.min_box_clearance_m >= PARAMS.eta_margin_m - 0.02
    assert r.sim_time_s < 60.0  # through the gap: the way round takes about 80 s


# Seed 5 at 2.1 m once passed the wall's far end at 0.178 m, 2 mm under the target: the box
# slid 4 cm in the pushers' grip in a 62° turn at 3 m. Tracking turns at their own, wider
# radius (wheels.tracking_turn_radius_m) keep it in place; now every case is held to it.
_CASES = [(seed, width) for width in (2.0, 2.1, 2.2) for seed in range(1, 11)]


@pytest.mark.parametrize(("seed", "width_m"), _CASES)
def test_a_gap_too_narrow_for_the_noise_is_passed_safely_or_gone_round_never_stalled(
    width_m: float, seed: int
) -> None:
    """0.2, 0.25, 0.3 m each side of the box: the mapped gap (its edges crept 14-18 cm in by
    the noise) is narrower than box + 2 margins + 2 allowances, so the pass-or-go-round choice
    is made at the planning range: round both obstacles (~73 s), or through when it fits.
    Before: 0/10 (2.0, 2.2 m: stalled in front of the gap, box 9-16 cm from it)."""
    r = run(gap_scenario(width_m), seed, noise=MODERATE_NOISE, keep_trace=True)
    assert not any(mode == Mode.STALLED for _, mode, _ in r.trace)
    assert r.success and r.obstacle_collisions == 0 and r.wheel_limit_violations == 0
    assert r.min_box_clearance_m >= PARAMS.eta_margin_m - 0.02


def test_a_gap_of_box_plus_margins_without_noise_is_gone_round() -> None:
    """Without noise the 2.0 m gap maps to 1.95-2.05 m (which 5 cm cell its corners' hits
    fall in): the allowance of half a cell makes it no passage. Before: stalled."""
    r = run(gap_scenario(2.0), 0, keep_trace=True)
    assert r.success and r.obstacle_collisions == 0
    assert r.min_box_clearance_m >= PARAMS.eta_margin_m - 0.02
    assert r.sim_time_s > 60.0  # round, not through


def test_a_pass_whose_corridor_closes_corrects_its_heading_instead_of_stalling() -> None:
    """The gap 0.4 m off the route, seed 1: the slip turn towards it ended with the planned
    corridor clear, then the map crept by more than the allowance while passing; the pass
    corrects with the smallest turn to a corridor clear now. Without the correction it
    started the paper's manoeuvre round both obstacles from inside the gap and stalled."""
    r = run(gap_scenario(2.4, offset_m=0.4), 1, noise=MODERATE_NOISE, keep_trace=True)
    assert not any(mode == Mode.STALLED for _, mode, _ in r.trace)
    assert r.success and r.obstacle_collisions == 0 and r.sim_time_s < 60.0
    assert r.min_box_clearance_m >= PARAMS.eta_margin_m - 0.02


def test_the_map_allowance_is_one_sigma_of_a_hit_at_full_range_plus_half_a_cell() -> None:
    from agents.strategy.mapping import MAP_ALLOWANCE_SIGMAS, hit_sigma_m, map_allowance_m
    from bus_schemas.scenario import NoiseSpec, SensorSpec

    sensors = SensorSpec()
    assert map_allowance_m(NoiseSpec(), sensors, 0.05) == pytest.approx(0.025)
    sigma = math.sqrt(0.02**2 + 0.01**2 + 25.0 * (0.008727**2 + 0.005236**2))
    assert hit_sigma_m(MODERATE_NOISE, 5.0) == pytest.approx(sigma)
    assert MAP_ALLOWANCE_SIGMAS == 1.0
    assert map_allowance_m(MODERATE_NOISE, sensors, 0.05) == pytest.approx(sigma + 0.025)
    near = msgspec.structs.replace(sensors, lidar_range_m=2.5)
    assert map_allowance_m(MODERATE_NOISE, near, 0.05) < map_allowance_m(
        MODERATE_NOISE, sensors, 0.05
    )


def test_a_gap_narrower_than_box_plus_margins_is_never_driven_into() -> None:
    r = run(gap_scenario(1.9), 0)
    assert r.obstacle_collisions == 0
    assert r.min_box_clearance_m >= PARAMS.eta_margin_m - 0.02 or not r.success


def test_the_shipped_gap_noisy_is_passed_through_the_gap() -> None:
    r = run("gap_noisy", 4)
    assert r.success and r.obstacle_collisions == 0 and r.sim_time_s < 60.0
    assert r.min_box_clearance_m >= PARAMS.eta_margin_m - 0.02


def test_a_pass_that_stops_gaining_gives_the_avoidance_up_and_tracks_again() -> None:
    """After a partner froze mid-pass the pair re-forms slowly; that is no reason to stop for
    good: the pass is given up (the cluster not marked handled, so Eq. (10) plans afresh if
    it is still in the way), unlike a turn, which tries the other side and then stalls."""
    from agents.strategy.formation import _expired
    from agents.strategy.modes import Event, Mode, next_mode

    event, avoidance, reason = _expired(Mode.AVOID_PASS, None, "avoid_pass: no progress")
    assert (event, avoidance, reason) == (Event.PASSED, None, "")
    assert next_mode(Mode.AVOID_PASS, event, Mode.AVOID_TURN_L) is Mode.TRACK_FORWARD


def _gap_pass_off_centre() -> tuple[FormationState, Pose, Pose, PerceptionView]:
    """gap_noisy + wheel noise, seed 7, at 23.0 s (the harness): the formation passes the gap
    8.6 cm left of its centre, heading 2.7° left; the left obstacle's mapped edge (x 7.5-8.5)
    runs at 1.09 m from its axis, one noisy cell at 1.0 m, 0.87 m ahead: 1 mm inside the
    corridor, i.e. already within η margin of the box. The right obstacle's edge is 1.2 m off."""
    theta = math.radians(2.7)
    left_edge = [Point(x_m=7.5 + 0.05 * k, y_m=1.09 + 0.086 + 0.05 * k * theta) for k in range(21)]
    noisy = Point(x_m=7.6 + 0.87, y_m=0.086 + 0.999 + 0.87 * theta)
    right_edge = [Point(x_m=7.5 + 0.05 * k, y_m=-1.15) for k in range(21)]
    points = (*left_edge, noisy, *right_edge)
    passing = Avoidance(Turn.RIGHT, left_edge[18], frozenset(points), slip=True, correction=True)
    state = FormationState(Mode.AVOID_PASS, Mode.AVOID_TURN_R, SPACING, avoidance=passing)
    left, right = pushers_at(7.6, 0.086, theta)
    return state, left, right, view(Point(x_m=20.0, y_m=0.0), *points)


def test_a_pass_whose_corridor_closes_inside_a_gap_corrects_away_from_the_nearer_side() -> None:
    """The correction's sweep must keep the clearance target (η margin − 2 cm), not the η
    margin itself: the point that closed the corridor is within η margin already, so with
    the full margin every turn was 'blocked' at 0°, the paper's manoeuvre round both
    obstacles started from inside the gap, its turn guard stopped it, and the formation
    stalled there for good (gap_noisy + wheel noise, seeds 7 and 8: not delivered)."""
    state, left, right, seen = _gap_pass_off_centre()
    after = formation_step(state, left, right, seen, PARAMS, ROBOT, BOX, map_allowance_m=0.081)
    assert after.mode is Mode.AVOID_TURN_R  # away from the left obstacle
    assert after.avoidance is not None and after.avoidance.slip and after.avoidance.correction
