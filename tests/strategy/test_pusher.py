"""A pusher's wheels: the mode's law, formation feedback by slowing only, staleness."""

from __future__ import annotations

import math
import random

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.strategy.box_edge import Interval
from agents.strategy.formation import FormationState, ShapeEstimate
from agents.strategy.geometry import Pose
from agents.strategy.modes import Mode
from agents.strategy.pusher import (
    AGAINST_TURN_FACTOR,
    RESQUARE_RADIUS_M,
    RESQUARE_YAW_RAD,
    base_wheels,
    box_gap_m,
    box_lost,
    box_seen,
    is_stale,
    mode_wheels,
    partner_stale,
    perception_stale,
    pusher_wheels,
    recentre_turn,
    resquare_turn,
    turns_against,
)
from agents.strategy.wheels import (
    PusherSide,
    Turn,
    WheelSpeeds,
    body_velocity,
    common_centre_turn_wheels,
    satisfies_eq5,
)
from bus_schemas.messages import BoxSensing
from tests.strategy.conftest import AXLE, BOX, PARAMS, PHI_MAX, ROBOT, SPACING, pushers_at
from tests.strategy.readings import mk_box, mk_pose
from tests.strategy.test_box_edge import face

OPEN_LOOP = msgspec.structs.replace(PARAMS, formation_gain=0.0)
RC = msgspec.structs.replace(PARAMS, recentre=True)  # re-centring on (the default)
OFF = msgspec.structs.replace(PARAMS, recentre=False)
FAN = (-math.radians(24.0), math.radians(12.0), 1.0)


def fan(gap_m: float, in_contact: bool) -> BoxSensing:
    """A box face square to the robot, gap_m ahead of its surface."""
    ranges = tuple(
        (ROBOT.radius_m + gap_m) / math.cos(FAN[0] + k * FAN[1]) - ROBOT.radius_m for k in range(5)
    )
    return mk_box(FAN[0], FAN[1], FAN[2], ranges, in_contact)


def wheels(
    mode: Mode,
    side: str,
    own: Pose,
    partner: Pose,
    view: BoxSensing | None = None,
    params: msgspec.Struct = PARAMS,
) -> WheelSpeeds:
    s = FormationState(mode, mode, SPACING)  # no shape estimate yet: measured from the poses
    return pusher_wheels(s, side, own, partner, view, params, ROBOT, BOX)  # type: ignore[arg-type]


def test_mode_laws() -> None:
    for mode in (Mode.TRACK_FORWARD, Mode.AVOID_APPROACH, Mode.AVOID_PASS):
        assert mode_wheels(mode, "left", PARAMS, ROBOT, SPACING) == WheelSpeeds(8.0, 8.0)
    for mode in (Mode.STOP, Mode.DONE):
        assert mode_wheels(mode, "right", PARAMS, ROBOT, SPACING) == WheelSpeeds(0.0, 0.0)
    # Avoidance turns at turn_radius_m (3 m), Eq. (15)'s tracking turns at the wider
    # track_turn_radius_m (3.5 m): a long turn at 3 m slides a heavy box outward.
    for mode, turn, radius in (
        (Mode.TRACK_TURN_L, Turn.LEFT, 3.5),
        (Mode.TRACK_TURN_R, Turn.RIGHT, 3.5),
        (Mode.AVOID_TURN_L, Turn.LEFT, 3.0),
        (Mode.AVOID_TURN_R, Turn.RIGHT, 3.0),
    ):
        for side in ("left", "right"):
            assert mode_wheels(mode, side, PARAMS, ROBOT, SPACING) == common_centre_turn_wheels(
                turn, side, radius, SPACING, AXLE, PHI_MAX
            )


def test_open_loop_gain_zero_is_the_paper_law() -> None:
    left, right = pushers_at(0.0, 0.0)
    ahead = mk_pose(left.x_m + 0.05, left.y_m, 0.02)  # ahead and turned: the paper does not care
    assert wheels(Mode.TRACK_FORWARD, "left", ahead, right, fan(0.0, True), OPEN_LOOP) == (
        WheelSpeeds(8.0, 8.0)
    )


def test_stop_is_zero_whatever_the_feedback() -> None:
    _left, right = pushers_at(0.0, 0.0)
    assert wheels(Mode.STOP, "left", mk_pose(1, 1, 1), right, fan(0.0, True)) == (0.0, 0.0)


def test_the_pusher_ahead_slows_both_wheels() -> None:
    """Left pusher 2 cm ahead: it slows by 3/m · 0.02 m = 6 %, the right one not at all."""
    left, right = pushers_at(0.0, 0.0)
    ahead = mk_pose(left.x_m + 0.02, left.y_m, 0.0)
    lw = wheels(Mode.TRACK_FORWARD, "left", ahead, right)
    rw = wheels(Mode.TRACK_FORWARD, "right", right, ahead)
    # (The spacing grows by 0.2 mm, a 0.01 % heading term: hence abs=2e-3.)
    assert tuple(lw) == pytest.approx((8.0 * 0.94, 8.0 * 0.94), abs=2e-3)
    assert tuple(rw) == pytest.approx((8.0, 8.0), abs=2e-3)


def test_heading_error_slows_the_wheel_on_the_side_to_turn_to() -> None:
    """Left pusher turned 0.02 rad left of its partner: it is 0.01 left of the bisector and must
    turn right, so its right wheel slows by 4/rad · 0.01 = 4 %; the partner's left wheel too.
    (The bisector turned by 0.01 also puts the left pusher 2·0.6·sin 0.01 = 1.2 cm 'ahead':
    3/m · 0.012 = 3.6 % off both its wheels.)"""
    left, right = pushers_at(0.0, 0.0)
    turned = mk_pose(left.x_m, left.y_m, 0.02)
    lw = wheels(Mode.TRACK_FORWARD, "left", turned, right)
    rw = wheels(Mode.TRACK_FORWARD, "right", right, turned)
    along = 1 - 3.0 * 1.2 * math.sin(0.01)
    assert tuple(lw) == pytest.approx((8.0 * along, 8.0 * along * 0.96), abs=1e-6)
    assert tuple(rw) == pytest.approx((8.0 * 0.96, 8.0), abs=1e-6)


def test_spacing_error_biases_the_heading_inwards() -> None:
    """Pushers 4 cm too far apart: each is 2 cm out, biased 0.5 rad/m · 0.02 = 0.01 rad inwards,
    so each slows its inner wheel by 4 %."""
    left, right = pushers_at(0.0, 0.0)
    wide_l, wide_r = mk_pose(0.0, 0.62, 0.0), mk_pose(0.0, -0.62, 0.0)
    lw = wheels(Mode.TRACK_FORWARD, "left", wide_l, wide_r)
    rw = wheels(Mode.TRACK_FORWARD, "right", wide_r, wide_l)
    assert tuple(lw) == pytest.approx((8.0, 8.0 * 0.96))
    assert tuple(rw) == pytest.approx((8.0 * 0.96, 8.0))
    del left, right


def test_contact_slack_lets_a_partner_that_lost_contact_catch_up() -> None:
    left, right = pushers_at(0.0, 0.0)
    touching = wheels(Mode.TRACK_FORWARD, "left", left, right, fan(0.0, True))
    lagging = wheels(Mode.TRACK_FORWARD, "right", right, left, fan(0.03, False))
    assert tuple(touching) == pytest.approx((8.0 * 0.96, 8.0 * 0.96))
    assert lagging == WheelSpeeds(8.0, 8.0)


def test_filtered_shape_is_used_when_present() -> None:
    left, right = pushers_at(0.0, 0.0)
    shape = ShapeEstimate(ahead_m=0.02, heading_diff_rad=0.0, spacing_m=SPACING)
    s = FormationState(Mode.TRACK_FORWARD, Mode.TRACK_FORWARD, SPACING, shape=shape)
    w = pusher_wheels(s, "left", left, right, None, PARAMS, ROBOT, BOX)
    assert tuple(w) == pytest.approx((8.0 * 0.94, 8.0 * 0.94))  # poses say 0, the state 2 cm


def test_box_gap_from_the_fan() -> None:
    assert box_gap_m(fan(0.03, False), ROBOT.radius_m) == pytest.approx(0.03)
    none = mk_box(FAN[0], FAN[1], 1.0, (1.0,) * 5, False)
    assert box_gap_m(none, ROBOT.radius_m) is None


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from(list(Mode)),
    st.sampled_from(["left", "right"]),
    st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-7, 7)),
    st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-7, 7)),
    st.booleans(),
    st.floats(0.0, 10.0),
    st.sampled_from(["common_centre", "paper_eq13", "rigid_pivot"]),
)
def test_eq05_pusher_wheels_always_within_bounds(
    mode: Mode,
    side: str,
    own: tuple[float, float, float],
    partner: tuple[float, float, float],
    contact: bool,
    gain: float,
    model: str,
) -> None:
    params = msgspec.structs.replace(PARAMS, formation_gain=gain, turn_model=model)
    w = wheels(mode, side, mk_pose(*own), mk_pose(*partner), fan(0.0, contact), params)
    assert satisfies_eq5(w, PHI_MAX)


def test_staleness_is_a_function_of_ticks() -> None:
    assert is_stale(10, None, 5)
    assert not is_stale(10, 5, 5)  # exactly the limit: still fresh
    assert is_stale(10, 4, 5)
    p_lim, q_lim = PARAMS.perception_stale_ticks, PARAMS.partner_stale_ticks
    assert perception_stale(100, 99 - p_lim, PARAMS) and not perception_stale(
        100, 100 - p_lim, PARAMS
    )
    assert partner_stale(100, 99 - q_lim, PARAMS) and not partner_stale(100, 100 - q_lim, PARAMS)


def test_a_pusher_that_has_not_seen_the_box_for_too_long_has_lost_it() -> None:
    assert box_seen(fan(0.3, False)) and box_seen(fan(0.0, True))
    assert not box_seen(mk_box(FAN[0], FAN[1], 1.0, (1.0,) * 5, False))  # all at range_max
    limit = PARAMS.box_lost_ticks
    assert not box_lost(100, 100 - limit, PARAMS)  # exactly the limit: not yet
    assert box_lost(100, 99 - limit, PARAMS)
    assert box_lost(100, None, PARAMS)  # never seen


def test_shape_filter_smooths_pose_noise_and_follows_a_real_change() -> None:
    import random

    from agents.strategy.formation import filter_shape, measure_shape

    left, right = pushers_at(0.0, 0.0)
    first = measure_shape(mk_pose(left.x_m + 0.02, left.y_m, 0.0), right)
    assert filter_shape(None, first) == first  # the first measurement as is
    assert first.ahead_m == pytest.approx(0.02) and first.spacing_m == pytest.approx(
        math.hypot(1.2, 0.02)
    )
    rng = random.Random(0)
    est = None
    raw, smooth = [], []
    for _ in range(400):
        noisy_l = mk_pose(left.x_m + rng.gauss(0, 0.01), left.y_m, rng.gauss(0, 0.005))
        noisy_r = mk_pose(right.x_m + rng.gauss(0, 0.01), right.y_m, rng.gauss(0, 0.005))
        m = measure_shape(noisy_l, noisy_r)
        est = filter_shape(est, m)
        raw.append(m.ahead_m)
        smooth.append(est.ahead_m)

    def spread(xs: list[float]) -> float:
        return math.sqrt(sum(x * x for x in xs[50:]) / len(xs[50:]))

    assert spread(smooth) < 0.4 * spread(raw)  # √(α/(2−α)) = 0.28 for white noise
    for _ in range(60):  # a real 3 cm lead is followed within 3 s
        est = filter_shape(est, measure_shape(mk_pose(left.x_m + 0.03, left.y_m, 0.0), right))
    assert est is not None and est.ahead_m == pytest.approx(0.03, abs=1e-3)


# ---------------------------------------------------------------------- re-centring


def test_recentre_turns_toward_the_side_the_box_surely_slid_to() -> None:
    thr = RC.recentre_offset_m
    left, right = Interval(thr + 0.01, thr + 0.03), Interval(-thr - 0.03, -thr - 0.01)
    assert recentre_turn(Mode.TRACK_FORWARD, left, RC) is Turn.LEFT
    assert recentre_turn(Mode.TRACK_FORWARD, right, RC) is Turn.RIGHT
    # Not sure enough: the bracket reaches inside the threshold (or straddles the centre).
    assert recentre_turn(Mode.TRACK_FORWARD, Interval(thr - 0.005, thr + 0.05), RC) is None
    assert recentre_turn(Mode.TRACK_FORWARD, Interval(-0.05, 0.05), RC) is None
    assert recentre_turn(Mode.TRACK_FORWARD, None, RC) is None  # no edge seen
    assert recentre_turn(Mode.TRACK_FORWARD, left, OFF) is None  # switched off


def test_recentre_tightens_a_tracking_turn_and_needs_more_to_turn_against_one() -> None:
    thr = RC.recentre_offset_m
    a_little_left = Interval(1.5 * thr, 1.8 * thr)
    assert recentre_turn(Mode.TRACK_TURN_L, a_little_left, RC) is Turn.LEFT
    assert recentre_turn(Mode.TRACK_TURN_R, a_little_left, RC) is None
    far_left = Interval(AGAINST_TURN_FACTOR * thr + 0.001, 0.1)
    assert recentre_turn(Mode.TRACK_TURN_R, far_left, RC) is Turn.LEFT


def test_recentre_against_a_tracking_turn_only_while_its_budget_lasts() -> None:
    """``against_ok`` False (pusher_tick: the turn's budget spent): no turn against the
    tracking turn; tightening it, which only speeds it up, and re-centring while driving
    straight go on."""
    far_left = Interval(0.1, 0.2)
    assert recentre_turn(Mode.TRACK_TURN_R, far_left, RC, against_ok=True) is Turn.LEFT
    assert recentre_turn(Mode.TRACK_TURN_R, far_left, RC, against_ok=False) is None
    assert recentre_turn(Mode.TRACK_TURN_L, far_left, RC, against_ok=False) is Turn.LEFT
    assert recentre_turn(Mode.TRACK_FORWARD, far_left, RC, against_ok=False) is Turn.LEFT


def test_a_box_slid_to_the_far_pushers_corner_is_recentred_against_the_turn_budget_or_not() -> None:
    """Beyond (W_box − D)/2 the pusher on the other side pushes at the box's corner and the
    box no longer turns with the pair (target_behind + wheel slip, seed 5: 0.25 m out, the
    U-turn never finished): the spent budget no longer holds the re-centring back. Up to it,
    it does."""
    from agents.strategy.pusher import corner_offset_m

    corner = corner_offset_m(BOX, SPACING)
    assert corner == pytest.approx((1.6 - 1.2) / 2.0)
    beyond = Interval(-corner - 0.04, -corner - 0.001)  # slid right, out of a left turn
    short = Interval(-corner - 0.04, -corner + 0.001)  # not surely beyond it
    assert recentre_turn(Mode.TRACK_TURN_L, beyond, RC, False, corner) is Turn.RIGHT
    assert recentre_turn(Mode.TRACK_TURN_L, short, RC, False, corner) is None
    assert recentre_turn(Mode.TRACK_TURN_L, beyond, RC, False) is None  # no corner given
    assert recentre_turn(Mode.TRACK_TURN_L, beyond, OFF, False, corner) is None  # switched off


def test_turns_against_says_when_the_budget_is_being_spent() -> None:
    view = _slid_box("left", 0.12)
    for mode, against in (
        (Mode.TRACK_TURN_R, True),
        (Mode.TRACK_TURN_L, False),  # tightening
        (Mode.TRACK_FORWARD, False),
        (Mode.AVOID_TURN_R, False),  # no re-centring there at all
    ):
        state = FormationState(mode, mode, SPACING)
        assert turns_against(state, "left", view, RC, ROBOT, BOX) is against
    centred = FormationState(Mode.TRACK_TURN_R, Mode.TRACK_TURN_R, SPACING)
    assert not turns_against(centred, "left", _slid_box("left", 0.0), RC, ROBOT, BOX)
    assert not turns_against(centred, "left", view, OPEN_LOOP, ROBOT, BOX)
    assert not turns_against(centred, "left", view, OFF, ROBOT, BOX)  # switched off


@pytest.mark.parametrize(
    "mode",
    [Mode.AVOID_APPROACH, Mode.AVOID_TURN_L, Mode.AVOID_TURN_R, Mode.AVOID_PASS, Mode.STOP,
     Mode.DONE, Mode.STALLED],
)  # fmt: skip
def test_recentre_never_acts_outside_tracking(mode: Mode) -> None:
    """An avoidance keeps its planned geometry; a stopped formation stays stopped."""
    assert recentre_turn(mode, Interval(0.1, 0.2), RC) is None


def _slid_box(side: PusherSide, slid_m: float) -> BoxSensing:
    """The wide fan of a touching pusher when the box slid ``slid_m`` to the left."""
    edge = (BOX.width_m - SPACING) / 2.0 + (slid_m if side == "left" else -slid_m)
    return face(side, edge)


def test_a_slid_box_turns_the_pair_as_one_about_the_recentring_centre() -> None:
    """Both pushers see the box 8 cm to the right: both drive the common-centre turn of
    recentre_radius_m to the right (the same ω), inside Eq. (5)."""
    state = FormationState(Mode.TRACK_FORWARD, Mode.TRACK_FORWARD, SPACING)
    sides: tuple[PusherSide, ...] = ("left", "right")
    got = {side: base_wheels(state, side, _slid_box(side, -0.08), RC, ROBOT, BOX) for side in sides}
    for side, w in got.items():
        radius = RC.recentre_radius_m
        expected = common_centre_turn_wheels(Turn.RIGHT, side, radius, SPACING, AXLE, PHI_MAX)
        assert w == pytest.approx(expected) and satisfies_eq5(w, PHI_MAX)
    omegas = {round(body_velocity(w, ROBOT)[1], 9) for w in got.values()}
    assert len(omegas) == 1 and omegas.pop() < 0.0  # one rigid turn, clockwise
    centred = base_wheels(state, "left", _slid_box("left", 0.0), RC, ROBOT, BOX)
    assert centred == mode_wheels(Mode.TRACK_FORWARD, "left", RC, ROBOT, SPACING)


def test_no_recentring_in_the_papers_open_loop() -> None:
    own, partner = pushers_at(0.0, 0.0, 0.0)
    view = _slid_box("left", 0.1)
    assert wheels(Mode.TRACK_FORWARD, "left", own, partner, view, OPEN_LOOP) == WheelSpeeds(
        PHI_MAX, PHI_MAX
    )
    assert wheels(Mode.TRACK_FORWARD, "left", own, partner, view, RC)[0] < PHI_MAX / 2  # left
    switched_off = wheels(Mode.TRACK_FORWARD, "left", own, partner, view, OFF)
    assert switched_off.phi_l_radps == switched_off.phi_r_radps  # off: straight on


# ---------------------------------------------------------------------- re-squaring a spun box


def _spun_box(side: PusherSide, spun_rad: float) -> BoxSensing:
    """The wide fan of a touching pusher behind a box turned ``spun_rad`` counter-clockwise
    relative to it (a push at its corner): the face's depth falls by tan(spun) per metre to
    the left (box_edge.face_yaw_rad reads −spun)."""
    view = _slid_box(side, 0.0)
    ranges = []
    for k, reach in enumerate(view.ranges_m):
        angle = view.angle_min_rad + k * view.angle_increment_rad
        if reach >= view.range_max_m:
            ranges.append(reach)
            continue
        lateral = (reach + ROBOT.radius_m) * math.sin(angle)
        depth = ROBOT.radius_m + 0.02 - lateral * math.tan(spun_rad)
        ranges.append(max(depth / math.cos(angle) - ROBOT.radius_m, 0.0))
    return mk_box(view.angle_min_rad, view.angle_increment_rad, view.range_max_m, ranges, False)


@pytest.mark.parametrize("side", ["left", "right"])
def test_resquare_turns_with_a_spun_box_toward_the_side_it_turned_to(side: PusherSide) -> None:
    """Both pushers see the same spin, so both turn the same way, whichever end is near."""
    spun = RESQUARE_YAW_RAD + math.radians(5.0)
    assert resquare_turn(Mode.TRACK_FORWARD, _spun_box(side, spun), RC, ROBOT) is Turn.LEFT
    assert resquare_turn(Mode.TRACK_TURN_R, _spun_box(side, spun), RC, ROBOT) is Turn.LEFT
    assert resquare_turn(Mode.TRACK_TURN_L, _spun_box(side, -spun), RC, ROBOT) is Turn.RIGHT
    # Within the threshold (noise, a slight yaw the contact rule squares): nothing.
    small = RESQUARE_YAW_RAD - math.radians(1.0)
    assert resquare_turn(Mode.TRACK_FORWARD, _spun_box(side, small), RC, ROBOT) is None
    assert resquare_turn(Mode.TRACK_FORWARD, _slid_box(side, 0.05), RC, ROBOT) is None
    assert resquare_turn(Mode.TRACK_FORWARD, None, RC, ROBOT) is None
    assert resquare_turn(Mode.TRACK_FORWARD, _spun_box(side, spun), OFF, ROBOT) is None


@pytest.mark.parametrize(
    "mode",
    [Mode.AVOID_APPROACH, Mode.AVOID_TURN_L, Mode.AVOID_TURN_R, Mode.AVOID_PASS, Mode.STOP,
     Mode.DONE, Mode.STALLED],
)  # fmt: skip
def test_resquare_never_acts_outside_tracking(mode: Mode) -> None:
    assert resquare_turn(mode, _spun_box("left", math.radians(30.0)), RC, ROBOT) is None


def test_a_spun_box_turns_the_pair_with_it_before_any_other_law() -> None:
    """In a right tracking turn with the box spun 30° to the left, both pushers drive the
    common-centre turn of RESQUARE_RADIUS_M to the left (one ω, inside Eq. (5)): the spin
    comes before Eq. (15)'s turn and before re-centring."""
    state = FormationState(Mode.TRACK_TURN_R, Mode.TRACK_TURN_R, SPACING)
    sides: tuple[PusherSide, ...] = ("left", "right")
    spun = math.radians(30.0)
    got = {side: base_wheels(state, side, _spun_box(side, spun), RC, ROBOT, BOX) for side in sides}
    for side, w in got.items():
        expected = common_centre_turn_wheels(
            Turn.LEFT, side, RESQUARE_RADIUS_M, SPACING, AXLE, PHI_MAX
        )
        assert w == pytest.approx(expected) and satisfies_eq5(w, PHI_MAX)
    omegas = {round(body_velocity(w, ROBOT)[1], 9) for w in got.values()}
    assert len(omegas) == 1 and omegas.pop() > 0.0  # one rigid turn, counter-clockwise


@pytest.mark.parametrize("depth_m", [ROBOT.radius_m, ROBOT.radius_m + 0.05, ROBOT.radius_m + 0.3])
def test_range_noise_never_reads_a_square_face_as_spun(depth_m: float) -> None:
    """600 readings of a square face under noisy_static's 2 cm range noise (seeded), touching,
    5 cm and 30 cm off, the edge near and far: none asks for a re-squaring turn."""
    rng = random.Random(7)
    for _ in range(300):
        noise = tuple(rng.gauss(0.0, 0.02) for _ in range(41))
        for side, edge_m in (("left", 0.2), ("right", 0.05)):
            view = face(side, edge_m, depth_m, noise=noise)  # type: ignore[arg-type]
            assert resquare_turn(Mode.TRACK_FORWARD, view, RC, ROBOT) is None
