"""Eq. (5), the turning laws (Eq. (13) as printed, rigid pivot, common centre), Eq. (16).

Expected numbers are worked out by hand from r = 0.05 m, d = 0.3 m, D = 1.2 m, φ̇_MAX = 8 rad/s.
"""

from __future__ import annotations

import math

import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.strategy.wheels import (
    Turn,
    WheelSpeeds,
    body_velocity,
    clamp_eq5,
    common_centre_turn_wheels,
    eq13_turn_wheels,
    eq16_virtual_speed,
    forward_wheels,
    rigid_pivot_turn_wheels,
    satisfies_eq5,
    tracking_turn_radius_m,
    turn_radius_about_virtual_m,
    turn_wheels,
)
from tests.strategy.conftest import AXLE, PARAMS, PHI_MAX, R_WHEEL, ROBOT, SPACING


def _approx(w: WheelSpeeds, left: float, right: float) -> None:
    assert w.phi_l_radps == pytest.approx(left, abs=1e-9)
    assert w.phi_r_radps == pytest.approx(right, abs=1e-9)


def _turn_centre_y(w: WheelSpeeds, y_robot: float) -> float:
    """Lateral position of a robot's instantaneous turning centre (robot heading +x)."""
    v, omega = body_velocity(w, ROBOT)
    return y_robot + v / omega


# ---------------------------------------------------------------------- Eq. (5)


def test_eq05_constraint_check_and_clamp() -> None:
    assert satisfies_eq5(WheelSpeeds(0.0, 8.0), 8.0)
    assert not satisfies_eq5(WheelSpeeds(-1e-6, 1.0), 8.0)
    assert not satisfies_eq5(WheelSpeeds(1.0, 8.000001), 8.0)
    assert not satisfies_eq5(WheelSpeeds(math.nan, 1.0), 8.0)
    assert clamp_eq5(WheelSpeeds(-2.0, 9.0), 8.0) == WheelSpeeds(0.0, 8.0)
    assert clamp_eq5(WheelSpeeds(math.inf, math.nan), 8.0) == WheelSpeeds(0.0, 0.0)


@given(
    st.sampled_from(["common_centre", "paper_eq13", "rigid_pivot"]),
    st.sampled_from([Turn.LEFT, Turn.RIGHT]),
    st.sampled_from(["left", "right"]),
    st.floats(0.1, 20.0),
    st.floats(0.5, 3.0),
)
def test_eq05_every_turn_law_stays_in_bounds(
    model: str, turn: Turn, side: str, radius: float, spacing: float
) -> None:
    params = msgspec.structs.replace(PARAMS, turn_model=model, turn_radius_m=radius)
    w = turn_wheels(turn, side, params, ROBOT, spacing)  # type: ignore[arg-type]
    assert satisfies_eq5(w, PHI_MAX)


# ---------------------------------------------------------------------- Eq. (13)


def test_eq13_as_printed_values() -> None:
    # r_f = D = 1.2: (r_f + d)/(r_f + 2d) = 1.5/1.8, d/(r_f + 2d) = 0.3/1.8.
    fast, slow = 8.0 * 1.5 / 1.8, 8.0 * 0.3 / 1.8
    _approx(eq13_turn_wheels(Turn.RIGHT, "left", SPACING, AXLE, PHI_MAX), 8.0, fast)
    _approx(eq13_turn_wheels(Turn.RIGHT, "right", SPACING, AXLE, PHI_MAX), slow, 0.0)
    _approx(eq13_turn_wheels(Turn.LEFT, "left", SPACING, AXLE, PHI_MAX), 0.0, slow)
    _approx(eq13_turn_wheels(Turn.LEFT, "right", SPACING, AXLE, PHI_MAX), fast, 8.0)


def test_eq13_as_printed_is_not_rigid() -> None:
    """Ambiguity: Eq. (13) with r_f = D gives both pushers the same ω but turning centres d apart
    (q2 about y = 0.6 − 1.65 = −1.05, q3 about its own right wheel at −0.75)."""
    q2 = eq13_turn_wheels(Turn.RIGHT, "left", SPACING, AXLE, PHI_MAX)
    q3 = eq13_turn_wheels(Turn.RIGHT, "right", SPACING, AXLE, PHI_MAX)
    w2, w3 = body_velocity(q2, ROBOT)[1], body_velocity(q3, ROBOT)[1]
    assert w2 == pytest.approx(w3) == pytest.approx(-0.05 * 8.0 / 1.8)
    c2, c3 = _turn_centre_y(q2, 0.6), _turn_centre_y(q3, -0.6)
    assert c2 == pytest.approx(-1.05) and c3 == pytest.approx(-0.75)
    assert c3 - c2 == pytest.approx(AXLE)


def test_eq13_rigid_pivot_reading_shares_one_centre() -> None:
    """r_f := D − d: wheels φ_MAX·{0, d, D, D+d}/(D+d) = {0, 1.6, 6.4, 8}; one centre at −0.75."""
    q2 = rigid_pivot_turn_wheels(Turn.RIGHT, "left", SPACING, AXLE, PHI_MAX)
    q3 = rigid_pivot_turn_wheels(Turn.RIGHT, "right", SPACING, AXLE, PHI_MAX)
    _approx(q2, 8.0, 6.4)
    _approx(q3, 1.6, 0.0)
    assert _turn_centre_y(q2, 0.6) == pytest.approx(-0.75)
    assert _turn_centre_y(q3, -0.6) == pytest.approx(-0.75)


def test_eq13_common_centre_turn_values_and_rigidity() -> None:
    """R = 3: wheels 8·{3.75, 3.45, 2.55, 2.25}/3.75 = {8, 7.36, 5.44, 4.8}, one centre at −3."""
    q2 = common_centre_turn_wheels(Turn.RIGHT, "left", 3.0, SPACING, AXLE, PHI_MAX)
    q3 = common_centre_turn_wheels(Turn.RIGHT, "right", 3.0, SPACING, AXLE, PHI_MAX)
    _approx(q2, 8.0, 7.36)
    _approx(q3, 5.44, 4.8)
    assert _turn_centre_y(q2, 0.6) == pytest.approx(-3.0)
    assert _turn_centre_y(q3, -0.6) == pytest.approx(-3.0)
    # TurnL is the mirror image: the right pusher's right wheel is the outer one.
    _approx(common_centre_turn_wheels(Turn.LEFT, "right", 3.0, SPACING, AXLE, PHI_MAX), 7.36, 8.0)
    _approx(common_centre_turn_wheels(Turn.LEFT, "left", 3.0, SPACING, AXLE, PHI_MAX), 4.8, 5.44)


def test_common_centre_innermost_wheel_reaches_zero_at_r_075() -> None:
    q3 = common_centre_turn_wheels(Turn.RIGHT, "right", 0.75, SPACING, AXLE, PHI_MAX)
    assert q3.phi_r_radps == pytest.approx(0.0, abs=1e-12)
    below = msgspec.structs.replace(PARAMS, turn_radius_m=0.5)
    assert turn_wheels(Turn.RIGHT, "right", below, ROBOT, SPACING).phi_r_radps == 0.0  # clamped


def test_turn_model_selects_the_law() -> None:
    for model, expected in (
        ("paper_eq13", eq13_turn_wheels(Turn.LEFT, "left", SPACING, AXLE, PHI_MAX)),
        ("rigid_pivot", rigid_pivot_turn_wheels(Turn.LEFT, "left", SPACING, AXLE, PHI_MAX)),
        ("common_centre", common_centre_turn_wheels(Turn.LEFT, "left", 3.0, SPACING, AXLE, 8.0)),
    ):
        params = msgspec.structs.replace(PARAMS, turn_model=model)
        assert turn_wheels(Turn.LEFT, "left", params, ROBOT, SPACING) == expected
    assert turn_radius_about_virtual_m(PARAMS, ROBOT, SPACING) == 3.0
    pivot = msgspec.structs.replace(PARAMS, turn_model="rigid_pivot")
    assert turn_radius_about_virtual_m(pivot, ROBOT, SPACING) == pytest.approx(0.75)


# ---------------------------------------------------------------------- Eq. (16)


def test_eq16_virtual_robot_speed() -> None:
    fwd = forward_wheels(PHI_MAX)
    assert eq16_virtual_speed(False, fwd, fwd, R_WHEEL) == pytest.approx(0.4)  # r·φ_MAX
    # Eq. (13) as printed: the paper's claim v_vir = r·φ_MAX/2 (the four wheels sum to 2·φ_MAX).
    q2 = eq13_turn_wheels(Turn.RIGHT, "left", SPACING, AXLE, PHI_MAX)
    q3 = eq13_turn_wheels(Turn.RIGHT, "right", SPACING, AXLE, PHI_MAX)
    assert eq16_virtual_speed(True, q2, q3, R_WHEEL) == pytest.approx(0.2)
    # Common centre: Ω·R with Ω = r·φ_MAX/(R + D/2 + d/2) = 0.4/3.75, i.e. 0.32 m/s.
    c2 = common_centre_turn_wheels(Turn.RIGHT, "left", 3.0, SPACING, AXLE, PHI_MAX)
    c3 = common_centre_turn_wheels(Turn.RIGHT, "right", 3.0, SPACING, AXLE, PHI_MAX)
    assert eq16_virtual_speed(True, c2, c3, R_WHEEL) == pytest.approx(0.4 / 3.75 * 3.0)


def test_tracking_turns_use_their_own_radius_for_a_common_centre_turn_only() -> None:
    """A tracking turn at track_turn_radius_m: both pushers share one centre R_t to the side
    (rigid), the outer wheel at φ̇_MAX; the pivot models have one geometry for every turn."""
    params = msgspec.structs.replace(PARAMS, turn_radius_m=3.0, track_turn_radius_m=4.0)
    assert tracking_turn_radius_m(params, ROBOT, SPACING) == 4.0
    for turn in (Turn.LEFT, Turn.RIGHT):
        q2 = turn_wheels(turn, "left", params, ROBOT, SPACING, tracking=True)
        q3 = turn_wheels(turn, "right", params, ROBOT, SPACING, tracking=True)
        centre = int(turn) * 4.0
        assert _turn_centre_y(q2, SPACING / 2) == pytest.approx(centre)
        assert _turn_centre_y(q3, -SPACING / 2) == pytest.approx(centre)
        assert max(*q2, *q3) == pytest.approx(PHI_MAX)
        assert turn_wheels(turn, "left", params, ROBOT, SPACING) == common_centre_turn_wheels(
            turn, "left", 3.0, SPACING, AXLE, PHI_MAX
        )
    for model in ("rigid_pivot", "paper_eq13"):
        pivot = msgspec.structs.replace(params, turn_model=model)
        assert tracking_turn_radius_m(pivot, ROBOT, SPACING) == turn_radius_about_virtual_m(
            pivot, ROBOT, SPACING
        )
        for side in ("left", "right"):
            assert turn_wheels(Turn.LEFT, side, pivot, ROBOT, SPACING, tracking=True) == (
                turn_wheels(Turn.LEFT, side, pivot, ROBOT, SPACING)
            )
