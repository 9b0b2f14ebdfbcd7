"""The pushers' shared decision: Eqs. (10), (11), (14), (15), the avoidance manoeuvre, and every
transition of the mode table it drives.

The formation is placed by hand: its virtual robot at (x, 0) heading +x unless said otherwise,
pushers at y = ±0.6. With R = 3 m, the box front at x_f = 0.95 m and half-width 0.8 m, the box's
far front corner sweeps ρ_max = √(0.95² + 3.8²) = 3.917 m about the turning centre, so the turn
is due once a point is within ρ_max + 0.25 = 4.167 m of it, and η looks that far ahead.
"""

from __future__ import annotations

import math
import random

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.strategy.formation import (
    Avoidance,
    FormationState,
    eq10_eta,
    eq10_eta_paper,
    eq11_turn,
    eq14_turn_end,
    eq15_reversal_band_m,
    eq15_track,
    formation_footprint,
    formation_step,
    initial_formation_state,
    needed_turn_angle,
    swept_radius_m,
    turn_clear_angle,
    turn_due,
)
from agents.strategy.geometry import Point, to_local
from agents.strategy.mapping import PerceptionView
from agents.strategy.modes import Mode
from agents.strategy.wheels import Turn
from tests.strategy.conftest import BOX, PARAMS, ROBOT, SPACING, pushers_at, view
from tests.strategy.readings import mk_pose

RHO_MAX = math.hypot(0.95, 3.8)
DUE = RHO_MAX + 0.25
FP = formation_footprint(ROBOT, BOX, SPACING)
FAR = Point(x_m=30.0, y_m=0.0)  # a destination far ahead
# Detection shows as an avoidance: the approach, or at once the turn when plan_turn found a
# clear corridor from this pose (which side: the avoidance's turn).
DETECTED = (Mode.AVOID_APPROACH, Mode.AVOID_TURN_L, Mode.AVOID_TURN_R)


def state(mode: Mode, **kw: object) -> FormationState:
    return FormationState(mode, mode, SPACING, **kw)  # type: ignore[arg-type]


def step(
    s: FormationState,
    at: tuple[float, float, float],
    perception: PerceptionView | None,
    partner_ok: bool = True,
) -> FormationState:
    left, right = pushers_at(*at)
    return formation_step(s, left, right, perception, PARAMS, ROBOT, BOX, partner_ok=partner_ok)


# ---------------------------------------------------------------------- Eq. (10)


def test_eq10_eta_uses_box_half_width() -> None:
    """Ambiguity: the printed η subtracts half the pusher spacing (0.6 m) although the box is
    0.8 m half-wide: a point 0.7 m off the centre line would hit the box yet pass the printed
    test. The η used subtracts W/2 + margin = 1.0 m."""
    left, right = pushers_at(0.0, 0.0)
    p = Point(x_m=3.0, y_m=0.7)
    printed = eq10_eta_paper(math.hypot(3.0, 0.7), math.atan2(0.7, 3.0), left, right)
    assert printed == pytest.approx(0.1)  # > 0: 'not in the way'
    assert eq10_eta(p, BOX.width_m, PARAMS.eta_margin_m) == pytest.approx(-0.3)  # in the way
    assert eq10_eta(Point(x_m=3.0, y_m=-1.05), BOX.width_m, 0.2) == pytest.approx(0.05)  # clear


def test_eq10_detection_needs_ahead_nearer_than_destination_and_within_lookahead() -> None:
    s = state(Mode.TRACK_FORWARD)
    assert step(s, (0, 0, 0), view(FAR, Point(x_m=4.0, y_m=0.5))).mode in DETECTED
    assert (
        step(s, (0, 0, 0), view(FAR, Point(x_m=4.0, y_m=1.05))).mode is Mode.TRACK_FORWARD
    )  # η > 0
    assert (
        step(s, (0, 0, 0), view(FAR, Point(x_m=-0.5, y_m=0.0))).mode is Mode.TRACK_FORWARD
    )  # behind
    # Decided at the planning range: the turn's look-ahead (4.167 m) + PLAN_AHEAD_M (1 m).
    assert step(s, (0, 0, 0), view(FAR, Point(x_m=5.1, y_m=0.0))).mode in DETECTED
    assert (
        step(s, (0, 0, 0), view(FAR, Point(x_m=5.2, y_m=0.0))).mode is Mode.TRACK_FORWARD
    )  # > 5.167
    # Beyond the destination (3.5 m away) it does not matter.
    assert (
        step(s, (0, 0, 0), view(Point(x_m=3.5, y_m=0.0), Point(x_m=4.0, y_m=0.0))).mode
        is Mode.TRACK_FORWARD
    )


# ---------------------------------------------------------------------- Eq. (11)


def test_eq11_turns_away_from_the_point() -> None:
    q2, q3 = Point(x_m=0.0, y_m=0.6), Point(x_m=0.0, y_m=-0.6)
    assert eq11_turn(Point(x_m=3.0, y_m=0.2), q2, q3) is Turn.RIGHT  # left of centre
    assert eq11_turn(Point(x_m=3.0, y_m=-0.2), q2, q3) is Turn.LEFT
    assert eq11_turn(Point(x_m=3.0, y_m=0.0), q2, q3) is Turn.RIGHT  # the '≤'
    assert eq11_turn(Point(x_m=3.0, y_m=2.0), q2, q3) is Turn.RIGHT  # outside the span: still away
    assert eq11_turn(Point(x_m=3.0, y_m=-2.0), q2, q3) is Turn.LEFT


def test_eq11_slopes_in_the_virtual_frame_not_the_world_frame() -> None:
    """Ambiguity: Eq. (11)'s slopes as printed are world-frame. Heading +y, an obstacle ahead
    and to the left: world-frame slopes say TurnL (into it); the virtual frame says TurnR."""
    left, right = pushers_at(0.0, 0.0, math.pi / 2)  # left pusher at (-0.6, 0)
    obstacle = Point(x_m=-0.5, y_m=3.0)  # local (3.0, 0.5): ahead, left of centre
    k2 = (obstacle.y_m - left.y_m) / (obstacle.x_m - left.x_m)  # 3/0.1 = 30
    k3 = (obstacle.y_m - right.y_m) / (obstacle.x_m - right.x_m)  # 3/(-1.1) = -2.73
    world = Turn.RIGHT if abs(k2) <= k3 else Turn.LEFT
    assert (k2, k3) == pytest.approx((30.0, -3.0 / 1.1))
    assert world is Turn.LEFT
    vir = mk_pose(0.0, 0.0, math.pi / 2)
    local = eq11_turn(
        to_local(vir, obstacle),
        to_local(vir, Point(x_m=left.x_m, y_m=left.y_m)),
        to_local(vir, Point(x_m=right.x_m, y_m=right.y_m)),
    )
    assert local is Turn.RIGHT
    s = step(state(Mode.TRACK_FORWARD), (0, 0, math.pi / 2), view(Point(x_m=0, y_m=30), obstacle))
    assert s.avoidance is not None and s.avoidance.turn is Turn.RIGHT


def test_eq11_for_a_wall_takes_the_near_end() -> None:
    """A wall from y = 0.45 to 4.45 (the wall scenario): only its lower end is in the corridor,
    the short way round is right; mirrored, left."""
    wall = [Point(x_m=7.0, y_m=0.45 + 0.1 * k) for k in range(41)]
    s = step(state(Mode.TRACK_FORWARD), (2.9, 0, 0), view(FAR, *wall))
    assert s.mode in DETECTED and s.avoidance is not None
    assert s.avoidance.turn is Turn.RIGHT
    mirrored = [Point(x_m=p.x_m, y_m=-p.y_m) for p in wall]
    s = step(state(Mode.TRACK_FORWARD), (2.9, 0, 0), view(FAR, *mirrored))
    assert s.avoidance is not None and s.avoidance.turn is Turn.LEFT


def test_the_nearest_of_several_obstacles_is_avoided_first() -> None:
    a, b = (
        Point(x_m=1.2, y_m=0.5),
        Point(x_m=4.1, y_m=-0.5),
    )  # 3.06 m apart: two clusters, both in the way
    s = step(state(Mode.TRACK_FORWARD), (0, 0, 0), view(FAR, a, b))
    assert s.avoidance is not None
    assert s.avoidance.anchor == a and s.avoidance.cluster == {a}
    assert s.avoidance.turn is Turn.RIGHT


# ---------------------------------------------------------------------- turn start


def test_turn_starts_when_a_point_comes_within_rho_max_plus_margin_of_the_centre() -> None:
    """Point (4, 0.5), TurnR about (x, -3): due when (4 − x)² + 3.5² = 4.167², x = 1.739."""
    assert swept_radius_m(3.0, FP) == pytest.approx(RHO_MAX)
    x_due = 4.0 - math.sqrt(DUE**2 - 3.5**2)
    assert x_due == pytest.approx(1.739, abs=1e-3)
    p = Point(x_m=4.0, y_m=0.5)
    av = Avoidance(Turn.RIGHT, p, frozenset({p}))
    s = state(Mode.AVOID_APPROACH, avoidance=av)
    assert step(s, (x_due - 0.01, 0, 0), view(FAR, p)).mode is Mode.AVOID_APPROACH
    assert step(s, (x_due + 0.01, 0, 0), view(FAR, p)).mode is Mode.AVOID_TURN_R
    vir = mk_pose(x_due + 0.01, 0.0, 0.0)
    assert turn_due((p,), vir, Turn.RIGHT, 3.0, FP, 0.25)
    assert not turn_due((p,), mk_pose(x_due - 0.01, 0.0, 0.0), Turn.RIGHT, 3.0, FP, 0.25)


def test_turn_start_left_for_a_point_right_of_centre() -> None:
    p = Point(x_m=4.0, y_m=-0.5)
    s = step(state(Mode.TRACK_FORWARD), (0, 0, 0), view(FAR, p))
    assert s.mode in DETECTED and s.avoidance is not None
    assert s.avoidance.turn is Turn.LEFT
    assert step(s, (2.5, 0, 0), view(FAR, p)).mode is Mode.AVOID_TURN_L


def test_obstacle_seen_late_starts_the_turn_at_once() -> None:
    p = Point(x_m=2.5, y_m=0.5)  # from (0.5, 0): hypot(2.0, 3.5) = 4.03 from the centre, < 4.167
    assert math.hypot(2.0, 3.5) < DUE
    s = step(state(Mode.TRACK_FORWARD), (0.5, 0, 0), view(FAR, p))
    assert s.mode is Mode.AVOID_TURN_R
    s = step(state(Mode.TRACK_FORWARD), (0.5, 0, 0), view(FAR, Point(x_m=2.5, y_m=-0.5)))
    assert s.mode is Mode.AVOID_TURN_L


def _brute_force_clear_angle(p: Point, turn: Turn, margin: float) -> float:
    a, b, h = FP.x_rear_m - margin, FP.x_front_m + margin, FP.half_width_m + margin
    cy = int(turn) * 3.0
    step_rad = math.radians(0.05)
    for k in range(int(2 * math.pi / step_rad)):
        ang = -int(turn) * k * step_rad  # the point seen from the rotating formation
        dx, dy = p.x_m, p.y_m - cy
        x = math.cos(ang) * dx - math.sin(ang) * dy
        y = math.sin(ang) * dx + math.cos(ang) * dy + cy
        if a <= x <= b and -h <= y <= h:
            return k * step_rad
    return math.inf


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-6.0, 6.0),
    st.floats(-7.0, 7.0),
    st.sampled_from([Turn.LEFT, Turn.RIGHT]),
    st.sampled_from([0.0, 0.25]),
)
def test_turn_clear_angle_matches_brute_force_rotation(
    x: float, y: float, turn: Turn, margin: float
) -> None:
    p = Point(x_m=x, y_m=y)
    analytic = turn_clear_angle((p,), turn, 3.0, FP, margin)
    brute = _brute_force_clear_angle(p, turn, margin)
    if math.isinf(analytic) or math.isinf(brute):
        assert (math.isinf(analytic) and math.isinf(brute)) or min(analytic, brute) > 6.2
    else:
        assert analytic == pytest.approx(brute, abs=math.radians(0.1))


def test_needed_turn_angle_by_hand() -> None:
    # TurnR about (0, -3), point (2.89, 0): at 46.07° about the centre, abeam at 90°.
    expected = math.pi / 2 - math.atan2(3.0, 2.89)
    assert needed_turn_angle(Point(x_m=2.89, y_m=0.0), Turn.RIGHT, 3.0) == pytest.approx(expected)
    assert needed_turn_angle(Point(x_m=2.89, y_m=0.0), Turn.LEFT, 3.0) == pytest.approx(expected)
    assert needed_turn_angle(Point(x_m=-1.0, y_m=0.5), Turn.RIGHT, 3.0) == 0.0  # already abeam


# ---------------------------------------------------------------------- Eq. (14) and the pass


def test_eq14_turn_ends_when_the_point_is_abeam_and_the_corridor_is_clear() -> None:
    assert eq14_turn_end(Point(x_m=0.0, y_m=1.2)) and eq14_turn_end(Point(x_m=-0.1, y_m=1.2))
    assert not eq14_turn_end(Point(x_m=0.01, y_m=1.2))
    p = Point(x_m=4.0, y_m=0.5)
    av = Avoidance(Turn.RIGHT, p, frozenset({p}))
    s = state(Mode.AVOID_TURN_R, avoidance=av)
    assert step(s, (3.5, -0.7, 0), view(FAR, p)).mode is Mode.AVOID_TURN_R  # local (0.5, 1.2)
    assert step(s, (4.0, -0.7, 0), view(FAR, p)).mode is Mode.AVOID_PASS  # local (0, 1.2)
    # Abeam, but another point of the same obstacle still in the corridor: keep turning.
    q = Point(x_m=6.0, y_m=0.0)  # local (2.0, 0.7)
    av2 = Avoidance(Turn.RIGHT, p, frozenset({p, q}))
    s2 = state(Mode.AVOID_TURN_R, avoidance=av2)
    assert step(s2, (4.0, -0.7, 0), view(FAR, p, q)).mode is Mode.AVOID_TURN_R


def test_pass_ends_when_the_whole_cluster_is_behind_by_the_margin_and_marks_it_handled() -> None:
    """Ambiguity: the paper's '…or the virtual robot passes the first point' would end at once;
    the pass lasts until every point is 0.3 m behind the pusher line."""
    p, q = Point(x_m=4.0, y_m=0.5), Point(x_m=4.6, y_m=0.9)
    av = Avoidance(Turn.RIGHT, p, frozenset({p, q}))
    s = state(Mode.AVOID_PASS, avoidance=av)
    assert step(s, (4.35, -0.7, 0), view(FAR, p, q)).mode is Mode.AVOID_PASS  # q: x = +0.25
    done = step(s, (4.95, -0.7, 0), view(FAR, p, q))  # q: x = −0.35
    assert done.mode is Mode.TRACK_FORWARD
    assert done.handled == {p, q} and done.avoidance is None


def test_turn_end_and_pass_are_mirror_images_for_turn_left() -> None:
    """No 'first pusher' asymmetry: the TurnL case is the TurnR case mirrored in y."""
    p, q = Point(x_m=4.0, y_m=-0.5), Point(x_m=4.6, y_m=-0.9)
    av = Avoidance(Turn.LEFT, p, frozenset({p, q}))
    turning = state(Mode.AVOID_TURN_L, avoidance=av)
    assert step(turning, (3.5, 0.7, 0), view(FAR, p, q)).mode is Mode.AVOID_TURN_L
    assert step(turning, (4.0, 0.7, 0), view(FAR, p, q)).mode is Mode.AVOID_PASS
    passing = state(Mode.AVOID_PASS, avoidance=av)
    assert step(passing, (4.35, 0.7, 0), view(FAR, p, q)).mode is Mode.AVOID_PASS
    assert step(passing, (4.95, 0.7, 0), view(FAR, p, q)).mode is Mode.TRACK_FORWARD


def test_handled_points_do_not_fire_again() -> None:
    p = Point(x_m=4.0, y_m=0.0)
    fresh = state(Mode.TRACK_FORWARD)
    handled = state(Mode.TRACK_FORWARD, handled=frozenset({p}))
    assert step(fresh, (0, 0, 0), view(FAR, p)).mode in DETECTED
    assert step(handled, (0, 0, 0), view(FAR, p)).mode is Mode.TRACK_FORWARD


def test_a_new_obstacle_during_the_pass_starts_a_new_avoidance() -> None:
    p, new = Point(x_m=4.0, y_m=0.5), Point(x_m=8.0, y_m=-0.6)
    av = Avoidance(Turn.RIGHT, p, frozenset({p}))
    s = step(state(Mode.AVOID_PASS, avoidance=av), (4.2, -0.7, 0), view(FAR, p, new))
    assert s.mode in DETECTED and s.avoidance is not None
    assert s.avoidance.anchor == new and s.avoidance.turn is Turn.RIGHT  # local y = +0.1
    s = step(state(Mode.AVOID_PASS, avoidance=av), (5.5, -0.7, 0), view(FAR, p, new))
    assert s.mode is Mode.AVOID_TURN_R  # hypot(2.5, 3) < 4.167: due at once
    s = step(
        state(Mode.AVOID_PASS, avoidance=av), (5.5, -0.7, 0), view(FAR, p, Point(x_m=8.0, y_m=-0.9))
    )
    assert s.mode is Mode.AVOID_TURN_L  # right of centre: left, due at once


# ---------------------------------------------------------------------- Eq. (15)


def test_eq15_bands() -> None:
    assert eq15_track(0.15, 0.15) is None and eq15_track(-0.15, 0.15) is None
    assert eq15_track(0.16, 0.15) is Turn.LEFT
    assert eq15_track(-0.16, 0.15) is Turn.RIGHT


@pytest.mark.parametrize(
    ("mode", "dest", "expected"),
    [
        (Mode.TRACK_FORWARD, (20.0, 0.1), Mode.TRACK_FORWARD),
        (Mode.TRACK_FORWARD, (20.0, 0.2), Mode.TRACK_TURN_L),
        (Mode.TRACK_FORWARD, (20.0, -0.2), Mode.TRACK_TURN_R),
        # Hysteresis: a turn continues inside ±δ down to ±δ/2.
        (Mode.TRACK_TURN_L, (20.0, 0.1), Mode.TRACK_TURN_L),
        (Mode.TRACK_TURN_L, (20.0, 0.05), Mode.TRACK_FORWARD),
        (Mode.TRACK_TURN_L, (20.0, -0.2), Mode.TRACK_TURN_R),
        (Mode.TRACK_TURN_R, (20.0, -0.1), Mode.TRACK_TURN_R),
        (Mode.TRACK_TURN_R, (20.0, -0.05), Mode.TRACK_FORWARD),
        (Mode.TRACK_TURN_R, (20.0, 0.2), Mode.TRACK_TURN_L),
        # Destination behind: Eq. (15) alone would drive away (|y| ≤ δ); keep turning instead,
        # to the side of y, and never flip sides halfway through.
        (Mode.TRACK_FORWARD, (-10.0, 0.05), Mode.TRACK_TURN_L),
        (Mode.TRACK_FORWARD, (-10.0, -0.05), Mode.TRACK_TURN_R),
        (Mode.TRACK_TURN_R, (-10.0, 0.5), Mode.TRACK_TURN_R),
        (Mode.TRACK_TURN_L, (-10.0, -0.5), Mode.TRACK_TURN_L),
    ],
)
def test_eq15_tracking_transitions(mode: Mode, dest: tuple[float, float], expected: Mode) -> None:
    assert step(state(mode), (0, 0, 0), view(Point(x_m=dest[0], y_m=dest[1]))).mode is expected


def _track(s: FormationState, dest: tuple[float, float], sigma_rad: float) -> FormationState:
    left, right = pushers_at(0.0, 0.0, 0.0)
    perception = view(Point(x_m=dest[0], y_m=dest[1]))
    return formation_step(
        s, left, right, perception, PARAMS, ROBOT, BOX, heading_sigma_rad=sigma_rad
    )


def test_eq15_a_reversal_needs_the_band_plus_the_heading_noise_at_the_aims_distance() -> None:
    """Hysteresis on Eq. (15)'s reversals: after a left tracking turn, a right one needs
    |y| > δ + 4 σ_θ · distance (noisy_static's 0.3°: 0.57 m at 20 m, 0.19 m at 2 m), not δ;
    a turn to the same side, and any turn without noise, keeps the paper's δ."""
    sigma = 0.005236
    assert eq15_reversal_band_m(0.15, 20.0, sigma) == pytest.approx(0.15 + 4 * 20 * sigma)
    assert eq15_reversal_band_m(0.15, 20.0, 0.0) == 0.15
    after_left = state(Mode.TRACK_FORWARD, last_track_turn=Turn.LEFT)
    assert _track(after_left, (20.0, -0.3), sigma).mode is Mode.TRACK_FORWARD
    assert _track(after_left, (20.0, -0.6), sigma).mode is Mode.TRACK_TURN_R
    assert _track(after_left, (20.0, -0.3), 0.0).mode is Mode.TRACK_TURN_R  # the paper's δ
    assert _track(after_left, (20.0, 0.2), sigma).mode is Mode.TRACK_TURN_L  # same side: δ
    assert _track(after_left, (2.0, -0.2), sigma).mode is Mode.TRACK_TURN_R  # near: ~δ
    # Straight from a left turn that overshot: Forward, not a right turn.
    turning = state(Mode.TRACK_TURN_L)
    assert _track(turning, (20.0, -0.3), sigma).mode is Mode.TRACK_FORWARD
    assert _track(state(Mode.TRACK_FORWARD), (20.0, -0.3), sigma).mode is Mode.TRACK_TURN_R


def test_eq15_the_last_tracking_turn_is_remembered_through_forward_and_forgotten_after() -> None:
    s = _track(state(Mode.TRACK_FORWARD), (20.0, 0.3), 0.0)
    assert (s.mode, s.last_track_turn) == (Mode.TRACK_TURN_L, Turn.LEFT)
    s = _track(s, (20.0, 0.0), 0.0)
    assert (s.mode, s.last_track_turn) == (Mode.TRACK_FORWARD, Turn.LEFT)
    s = _track(s, (20.0, 0.0), 0.0)
    assert s.last_track_turn is Turn.LEFT
    stopped = formation_step(s, *pushers_at(0.0, 0.0, 0.0), None, PARAMS, ROBOT, BOX)
    assert (stopped.mode, stopped.last_track_turn) == (Mode.STOP, Turn.LEFT)
    avoiding = step(s, (0, 0, 0), view(FAR, Point(x_m=4.0, y_m=0.5)))
    assert avoiding.mode in DETECTED and avoiding.last_track_turn is None


def _reversals(modes: list[str]) -> int:
    """Tracking turns the other way than the tracking turn before, only tracking between."""
    count, last = 0, ""
    for mode in modes:
        if mode in ("track_turn_l", "track_turn_r"):
            count += bool(last) and mode != last
            last = mode
        elif mode != "track_forward":
            last = ""
    return count


def test_eq15_hysteresis_keeps_noise_from_reversing_the_tracking_turns() -> None:
    """The 2.8 m gap with noisy_static's noise, seed 1: before, 64 left/right reversals on
    the straight route (127 mode switches); the box still delivered, clear of both sides."""
    from tests.harness.closed_loop import MODERATE_NOISE, run
    from tests.harness.worlds import gap_scenario

    r = run(gap_scenario(2.8), 1, noise=MODERATE_NOISE, keep_trace=True)
    assert r.success and r.obstacle_collisions == 0
    assert _reversals([mode for _, mode, _ in r.trace]) <= 20


def test_tracking_turn_waits_while_its_sweep_would_touch_a_point() -> None:
    """A point left-front, outside the corridor (|y| = 1.07 > 1.0), but 26° into the left turn's
    sweep (margin 0.25); the destination at 45° left needs more: go straight for now."""
    p = Point(x_m=2.298, y_m=1.072)
    clear = turn_clear_angle((p,), Turn.LEFT, 3.0, FP, 0.25)
    assert math.degrees(clear) == pytest.approx(26.4, abs=0.5)
    dest = Point(x_m=10.0, y_m=10.0)
    assert step(state(Mode.TRACK_FORWARD), (0, 0, 0), view(dest, p)).mode is Mode.TRACK_FORWARD
    assert step(state(Mode.TRACK_FORWARD), (0, 0, 0), view(dest)).mode is Mode.TRACK_TURN_L


def test_tracking_turn_sweep_is_checked_at_the_tracking_radius() -> None:
    """A point left-front outside the corridor: a 3 m left turn clears it for 43.7°, the
    3.5 m tracking turn the pushers actually drive only for 37.9°. The destination 40° left:
    the check must use the radius driven (go straight for now); at 3 m the turn would start."""
    p = Point(x_m=3.0, y_m=1.6)
    assert math.degrees(turn_clear_angle((p,), Turn.LEFT, 3.0, FP, 0.25)) > 40.0
    assert math.degrees(turn_clear_angle((p,), Turn.LEFT, 3.5, FP, 0.25)) < 40.0
    a = math.radians(40.0)
    dest = Point(x_m=10.0 * math.cos(a), y_m=10.0 * math.sin(a))
    assert PARAMS.track_turn_radius_m == 3.5
    assert step(state(Mode.TRACK_FORWARD), (0, 0, 0), view(dest, p)).mode is Mode.TRACK_FORWARD
    left, right = pushers_at(0.0, 0.0)
    tight = msgspec.structs.replace(PARAMS, track_turn_radius_m=3.0)
    s = formation_step(state(Mode.TRACK_FORWARD), left, right, view(dest, p), tight, ROBOT, BOX)
    assert s.mode is Mode.TRACK_TURN_L


def test_moving_destination_is_led() -> None:
    """Ambiguity: track the truck where it will be (the watcher estimates its velocity). Truck
    10 m dead ahead moving +y at 0.1 m/s: 25 s at 0.4 m/s ⇒ aim 2.5 m to the left ⇒ TurnL, where
    the current position alone says Forward."""
    moving = PerceptionView(Point(x_m=10.0, y_m=0.0), 0.0, 0.1, ())
    assert step(state(Mode.TRACK_FORWARD), (0, 0, 0), moving).mode is Mode.TRACK_TURN_L
    assert step(state(Mode.TRACK_FORWARD), (0, 0, 0), view(Point(x_m=10.0, y_m=0.0))).mode is (
        Mode.TRACK_FORWARD
    )


# ---------------------------------------------------------------------- stop, resume, done


def test_starts_stopped_then_resumes_tracking() -> None:
    left, right = pushers_at(0.0, 0.0)
    s0 = initial_formation_state(left, right)
    assert s0.mode is Mode.STOP and s0.spacing_m == pytest.approx(SPACING)
    assert step(s0, (0, 0, 0), None).mode is Mode.STOP
    assert step(s0, (0, 0, 0), view(FAR)).mode is Mode.TRACK_FORWARD


def test_halt_keeps_the_avoidance_and_resume_returns_to_it() -> None:
    p = Point(x_m=4.0, y_m=0.5)
    av = Avoidance(Turn.RIGHT, p, frozenset({p}))
    s = state(Mode.AVOID_TURN_R, avoidance=av)
    for halted in (
        step(s, (3.0, 0, 0), None),  # stale or no perception
        step(s, (3.0, 0, 0), view(FAR, p), partner_ok=False),  # lost partner
        step(s, (3.0, 0, 0), view(None, p)),  # no destination
    ):
        assert halted.mode is Mode.STOP
        assert halted.previous is Mode.AVOID_TURN_R and halted.avoidance == av
        still = step(halted, (3.0, 0, 0), None)
        assert still.mode is Mode.STOP and still.previous is Mode.AVOID_TURN_R
        resumed = step(halted, (3.0, 0, 0), view(FAR, p))
        assert resumed.mode is Mode.AVOID_TURN_R and resumed.avoidance == av


def test_arrival_and_departure() -> None:
    # The box centre is estimated 0.55 m ahead of the virtual robot.
    near = Point(x_m=0.55 + 0.45, y_m=0.0)
    assert step(state(Mode.TRACK_FORWARD), (0, 0, 0), view(near)).mode is Mode.DONE
    assert step(state(Mode.AVOID_PASS), (0, 0, 0), view(near)).mode is Mode.DONE
    assert step(state(Mode.DONE), (0, 0, 0), view(Point(x_m=0.55 + 0.75, y_m=0))).mode is Mode.DONE
    assert step(state(Mode.DONE), (0, 0, 0), view(Point(x_m=0.55 + 0.85, y_m=0))).mode is (
        Mode.TRACK_FORWARD
    )


# ---------------------------------------------------------------------- determinism


def _drive(points: tuple[Point, ...]) -> list[FormationState]:
    """A straight drive past an obstacle, each step from the previous state."""
    s = state(Mode.TRACK_FORWARD)
    out = []
    for k in range(60):
        s = step(s, (0.1 * k, 0.0, 0.0), PerceptionView(FAR, 0.0, 0.0, points))
        out.append(s)
    return out


def test_same_inputs_same_states_whatever_the_point_order() -> None:
    obstacle = tuple(
        Point(x_m=5.0 + 0.05 * i, y_m=0.3 + 0.05 * j) for i in range(8) for j in range(8)
    )
    shuffled = list(obstacle)
    random.Random(3).shuffle(shuffled)
    first, second, third = _drive(obstacle), _drive(obstacle), _drive(tuple(shuffled))
    assert first == second == third
    visited = [s.mode for s in first]  # it did decide something
    assert Mode.AVOID_TURN_R in visited


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-5, 10), st.floats(-5, 5)), max_size=25),
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(-math.pi, math.pi),
    st.sampled_from(list(Mode)),
)
def test_formation_step_is_a_function_of_its_inputs(
    raw: list[tuple[float, float]], x: float, y: float, th: float, mode: Mode
) -> None:
    perception = PerceptionView(
        Point(x_m=8.0, y_m=3.0), 0.02, 0.0, tuple(sorted(Point(x_m=x, y_m=y) for x, y in raw))
    )
    s = state(mode)
    a = step(s, (x, y, th), perception)
    b = step(s, (x, y, th), perception)
    assert a == b
    assert isinstance(a.mode, Mode) and str(a.mode) == a.mode.value


def test_turn_model_changes_the_turn_start_geometry() -> None:
    """The rigid pivot's centre is the inner wheel, 0.75 m off: ρ_max = √(0.95² + 1.55²) = 1.82,
    due within 2.07 m of it, so the turn starts much later than with R = 3 (4.167 m)."""
    pivot = msgspec.structs.replace(PARAMS, turn_model="rigid_pivot")
    p = Point(x_m=4.0, y_m=0.5)
    av = Avoidance(Turn.RIGHT, p, frozenset({p}))
    s = state(Mode.AVOID_APPROACH, avoidance=av)
    left, right = pushers_at(2.5, 0.0)  # centre (2.5, -0.75): hypot(1.5, 1.25) = 1.95 < 2.07
    assert formation_step(s, left, right, view(FAR, p), PARAMS, ROBOT, BOX).mode is (
        Mode.AVOID_TURN_R
    )
    left, right = pushers_at(2.3, 0.0)  # hypot(1.7, 1.25) = 2.11 > 2.07: not yet
    assert formation_step(s, left, right, view(FAR, p), pivot, ROBOT, BOX).mode is (
        Mode.AVOID_APPROACH
    )
    left, right = pushers_at(2.5, 0.0)
    assert formation_step(s, left, right, view(FAR, p), pivot, ROBOT, BOX).mode is (
        Mode.AVOID_TURN_R
    )
