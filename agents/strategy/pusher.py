"""A pusher's own wheel speeds: the formation mode's law plus formation feedback; staleness.

The paper has no feedback: 'Forward' is equal wheel speeds, so any mismatch left by a turn grows
the separation linearly (notes/strategy.md). Constraint 1 lets a pusher sense the box, and it
knows its partner's pose from the partner's state messages, so it can hold the formation tuple
<X, Y, Φ> of Problem 1, **by slowing wheels only** (never below 0, never above the law's speed,
so Eq. (5) holds by construction), each term scaled by ``formation_gain`` (0 = the paper):

* *contact slack*: a pusher touching the box runs CONTACT_SLACK slower. If the box yaws and one
  pusher loses contact, the one still touching is the slower: the other catches up, and the box
  is pushed back square. Built on ``in_contact``, which is a clean signal, unlike the fan's
  ranges (2 cm noise on rays ±7 cm apart makes a face angle from one fan useless).
* *along-track*: the pusher ahead of its partner (virtual frame) slows in proportion.
* *heading*: a pusher whose heading differs from the virtual robot's slows the wheel on the side
  it must turn to, towards a heading biased to restore the nominal spacing.
"""

from __future__ import annotations

import math

from agents.strategy.box_edge import (
    Interval,
    box_offset_m,
    face_yaw_rad,
    front_rays,
    is_hit,
    ray_angle_rad,
)
from agents.strategy.formation import FormationState, measure_shape
from agents.strategy.geometry import Pose
from agents.strategy.modes import Mode
from agents.strategy.wheels import (
    STOPPED,
    PusherSide,
    Turn,
    WheelSpeeds,
    clamp_eq5,
    common_centre_turn_wheels,
    forward_wheels,
    side_sign,
    turn_wheels,
)
from bus_schemas.messages import BoxSensing
from bus_schemas.scenario import BoxSpec, RobotParams, StrategyParams

CONTACT_SLACK = 0.04  # fraction a pusher in contact runs slower than the law
ALONG_GAIN_PER_M = 3.0  # fraction slower per metre ahead of the partner
HEADING_GAIN_PER_RAD = 4.0  # fraction one wheel slows per radian of heading error
SPACING_GAIN_RAD_PER_M = 0.5  # heading bias per metre of spacing error
MAX_HEADING_BIAS_RAD = 0.05
MAX_SLOW = 0.5  # feedback never takes more than half of a wheel's speed


# ---------------------------------------------------------------------- staleness


def is_stale(tick: int, last_tick: int | None, limit_ticks: int) -> bool:
    """Data last seen at ``last_tick`` is stale at ``tick`` if never seen or older than the
    limit (exactly ``limit_ticks`` old is still fresh)."""
    return last_tick is None or tick - last_tick > limit_ticks


def perception_stale(tick: int, last_tick: int | None, params: StrategyParams) -> bool:
    return is_stale(tick, last_tick, params.perception_stale_ticks)


def partner_stale(tick: int, last_tick: int | None, params: StrategyParams) -> bool:
    return is_stale(tick, last_tick, params.partner_stale_ticks)


def box_seen(view: BoxSensing) -> bool:
    """Some ray of the fan's front (box_edge.FRONT_HALF_ANGLE_RAD) hits the box: a box seen
    only far to the side is not in front of the pusher any more."""
    return any(is_hit(view, k) for k in front_rays(view))


def box_lost(tick: int, last_seen_tick: int | None, params: StrategyParams) -> bool:
    """The fail safe for a pusher that has lost the box (sparse perception, a partner gone
    for long, a box knocked aside): not seen for longer than ``box_lost_ticks`` ⇒ stop."""
    return is_stale(tick, last_seen_tick, params.box_lost_ticks)


# ---------------------------------------------------------------------- wheel speeds


def mode_wheels(
    mode: Mode, side: PusherSide, params: StrategyParams, robot: RobotParams, spacing_m: float
) -> WheelSpeeds:
    """The open-loop law of a mode (the paper's): Forward, Eq. (13)-family turn, or stop."""
    if mode in (Mode.TRACK_FORWARD, Mode.AVOID_APPROACH, Mode.AVOID_PASS):
        return forward_wheels(robot.phi_max_radps)
    tracking = mode in (Mode.TRACK_TURN_L, Mode.TRACK_TURN_R)
    if mode in (Mode.TRACK_TURN_L, Mode.AVOID_TURN_L):
        return turn_wheels(Turn.LEFT, side, params, robot, spacing_m, tracking=tracking)
    if mode in (Mode.TRACK_TURN_R, Mode.AVOID_TURN_R):
        return turn_wheels(Turn.RIGHT, side, params, robot, spacing_m, tracking=tracking)
    return STOPPED


def box_gap_m(view: BoxSensing, robot_radius_m: float) -> float | None:
    """Mean distance from the robot's front to the box face, assuming the face square to the
    heading (each ray at angle a with surface range ρ meets it at x = (ρ + r)·cos a); None if
    no ray of the fan's front sees the box (the outer rays would weigh a yawed face's far
    end)."""
    gaps = [
        (view.ranges_m[k] + robot_radius_m) * math.cos(ray_angle_rad(view, k)) - robot_radius_m
        for k in front_rays(view)
        if is_hit(view, k)
    ]
    return sum(gaps) / len(gaps) if gaps else None


def dock_wheels(view: BoxSensing, robot: RobotParams) -> WheelSpeeds:
    """Full speed at the box: the wheel on the side of the front's hits slows by the mean hit
    angle (never below 0, never above the law's speed: Eq. (5) holds). Only the front: a wide
    fan behind a wide box sees more of it on the inner side, which is not where to steer."""
    angles = [ray_angle_rad(view, k) for k in front_rays(view) if is_hit(view, k)]
    base = forward_wheels(robot.phi_max_radps)
    if not angles:
        return base
    bearing = sum(angles) / len(angles)  # + = the box is to the left
    slow = min(HEADING_GAIN_PER_RAD * abs(bearing), MAX_SLOW)
    if bearing > 0.0:
        return WheelSpeeds(base.phi_l_radps * (1.0 - slow), base.phi_r_radps)
    return WheelSpeeds(base.phi_l_radps, base.phi_r_radps * (1.0 - slow))


# A re-centring turn against the tracking turn under way undoes some of Eq. (15)'s heading
# and the two can take turns for long (the box slides back out in each tracking turn): against
# a turn it needs this many times recentre_offset_m. Harness, seeds 0-4, worst (factor 1 → 2):
# paper_static_heavy 49.0 → 44.0 s, paper_dynamic_disturbed 58.9 → 55.3 s, paper_static with
# 3 m tracking turns 52.3 → 43.9 s; mean deviation 0.6-1.4 mm → 0.4-1.8 mm.
AGAINST_TURN_FACTOR = 2.0
# At most this long per tracking turn against it (counted by pusher_tick): where the box does
# not slide back (at a wider recentre_radius_m, with wheel slip), turning against Eq. (15) for
# as long as the offset lasts kept the formation from ever turning to the truck.
AGAINST_TURN_BUDGET_S = 3.0


def corner_offset_m(box: BoxSpec, spacing_m: float) -> float:
    """The box's offset at which the pusher on the other side pushes at its corner (the
    box's edge at that pusher's centre): (W_box − D)/2, 0.2 m for the paper's pair.

    Beyond it that pusher's push turns the box against the pair's turn, so the box no longer
    turns with the pair: target_behind + wheel slip, seed 5, slid 0.25 m outward in its > 180°
    tracking turn once the budget was spent and turned 38° in 70 s (time limit). A box slid
    this far is re-centred against a tracking turn whatever the budget: the turn cannot go on
    anyway. Below it the budget holds (re-centring against the turn from 6 cm, budget or not,
    kept the pair from ever completing the U-turn: 0 of 10 seeds, harness)."""
    return max(box.width_m - spacing_m, 0.0) / 2.0


# Tracking modes a re-centring turn may act in, and the turn each already drives (None: none).
_RECENTRE_MODES: dict[Mode, Turn | None] = {
    Mode.TRACK_FORWARD: None,
    Mode.TRACK_TURN_L: Turn.LEFT,
    Mode.TRACK_TURN_R: Turn.RIGHT,
}


def recentre_turn(
    mode: Mode,
    offset: Interval | None,
    params: StrategyParams,
    against_ok: bool = True,
    corner_m: float = math.inf,
) -> Turn | None:
    """The re-centring turn, if any: toward the side the box has slid to.

    In a common-centre turn the box's centre, ahead of the pushers, moves off their heading
    toward the outside of the turn, and the floor's drag slides it outward along their front:
    a turn toward the offset side slides the box back (measured: 0.34 m per radian turned at
    1.5 m, 0.05 m/rad at the tracking turns' 3.5 m, for the 10 kg box). Eq. (15) then turns the
    heading back at its wider radius, which slides it far less. Only while tracking (an
    avoidance manoeuvre keeps its planned geometry), and in a tracking turn only toward the
    side it turns already (it then turns tighter); only when the fan puts the offset beyond
    ``recentre_offset_m`` for sure (box_edge.py: the whole interval), so a coarse or noisy fan
    never turns the wrong way, and a fan that cannot see the edge never turns at all.

    Against a tracking turn it needs AGAINST_TURN_FACTOR times the offset, and only while
    ``against_ok`` (the turn's budget of AGAINST_TURN_BUDGET_S is not spent): a tracking turn
    that slides the box out as fast as the re-centring slides it back would otherwise never
    end, and one whose box does not slide back would never turn. A box surely beyond
    ``corner_m`` (corner_offset_m) is re-centred against the turn, budget spent or not.
    """
    if not params.recentre or offset is None or mode not in _RECENTRE_MODES:
        return None
    driving = _RECENTRE_MODES[mode]
    for turn, beyond_m in ((Turn.LEFT, offset.lo_m), (Turn.RIGHT, -offset.hi_m)):
        against = driving is not None and driving is not turn
        if against and not against_ok and beyond_m <= corner_m:
            continue
        limit_m = params.recentre_offset_m * (AGAINST_TURN_FACTOR if against else 1.0)
        if beyond_m > limit_m:
            return turn
    return None


# A box spun by a push at a corner (box_shoved: 20 N for 1 s, ~50° in 1.5 s) turns out of the
# pushers' grip faster than any turn of theirs can follow, and the pusher it turned away from is
# left behind its far end, off contact: the box-lost stop then parked it for good and the other
# pusher, alone, pivoted the box round itself (time limit). What brings it back is to turn the
# pair *with* the box until its face is square again (then Eq. (15) turns box and pair to the
# truck together): turning against the spin, going straight or stopping did not (harness,
# paper_static + box_shoved, the corner push moved to 16/20/24/28 s: 0 of 4 delivered with
# each; with the pair turning with it 4 of 4). The face's yaw comes from the wide fan's line
# fit (box_edge.face_yaw_rad: ~0.9° standard error under 2 cm range noise; the default 5 rays
# cannot tell), so this is part of re-centring.
RESQUARE_YAW_RAD = math.radians(5.0)  # a face yawed more than this: the box has been spun
# The re-squaring turn's radius about the virtual robot: tight (the box turns ~0.7 rad/s while
# it spins), and at least min_common_centre_radius_m (0.75 m) so no wheel runs backwards.
# Harness, same four push times: 0.75 m and 1.0 m deliver all four, 1.0 m 0.5-2 s sooner.
RESQUARE_RADIUS_M = 1.0
# A face is a line through this many hits at least: fewer (a corner, a box seen at the fan's
# edge while docking) give a slope that is no yaw. A face 0.1-0.5 m ahead fills 15-30 rays of
# the wide fan, also spun 50°.
RESQUARE_MIN_HITS = 8
# The off-contact clock stands still for at most this long per re-squaring (pusher_tick):
# afterwards docking and the box-lost stop apply as ever, so a fan that keeps reading a yaw
# (a wrong one) cannot keep a pusher driving off contact for good. box_shoved's spin is
# squared within ~2-3 s.
RESQUARE_BUDGET_S = 5.0


def resquare_turn(
    mode: Mode, view: BoxSensing | None, params: StrategyParams, robot: RobotParams
) -> Turn | None:
    """The turn that squares the pair to a spun box again, if any: toward the side the box
    has turned to (its face, seen by this pusher's own fan, yawed beyond RESQUARE_YAW_RAD).

    A box turned counter-clockwise (seen from behind: its left end nearer) shows a face whose
    depth falls to the left, ``face_yaw_rad`` < 0: turn left. Only with re-centring on (it
    needs the wide fan, and RESQUARE_MIN_HITS of its rays on the box), only while tracking,
    like the re-centring turn, and it comes first:
    an edge is not read off a yawed face anyway (box_edge.face_square)."""
    if not params.recentre or view is None or mode not in _RECENTRE_MODES:
        return None
    top = view.range_max_m
    if sum(1 for reach in view.ranges_m if 0.0 <= reach < top) < RESQUARE_MIN_HITS:
        return None
    yaw = face_yaw_rad(view, robot.radius_m)
    if yaw is None or abs(yaw) <= RESQUARE_YAW_RAD:
        return None
    return Turn.LEFT if yaw < 0.0 else Turn.RIGHT


def _offset(
    state: FormationState,
    side: PusherSide,
    box_view: BoxSensing | None,
    params: StrategyParams,
    robot: RobotParams,
    box: BoxSpec,
) -> Interval | None:
    """The box's offset as recentre_turn reads it; not measured where that rule would not
    look at it (re-centring off, not tracking): the fan's edge fit is a third of a pusher's
    tick (cProfile, paper_static)."""
    if box_view is None or not params.recentre or state.mode not in _RECENTRE_MODES:
        return None
    return box_offset_m(box_view, side, robot.radius_m, box.width_m, state.spacing_m)


def turns_against(
    state: FormationState,
    side: PusherSide,
    box_view: BoxSensing | None,
    params: StrategyParams,
    robot: RobotParams,
    box: BoxSpec,
) -> bool:
    """Whether the re-centring rule, budget allowing, turns against the tracking turn under
    way (what pusher_tick counts against AGAINST_TURN_BUDGET_S)."""
    if params.formation_gain <= 0.0:
        return False
    driving = _RECENTRE_MODES.get(state.mode)
    offset = _offset(state, side, box_view, params, robot, box)
    turn = recentre_turn(state.mode, offset, params)
    return driving is not None and turn is not None and turn is not driving


def base_wheels(
    state: FormationState,
    side: PusherSide,
    box_view: BoxSensing | None,
    params: StrategyParams,
    robot: RobotParams,
    box: BoxSpec,
    against_ok: bool = True,
) -> WheelSpeeds:
    """The mode's law, or the re-squaring turn (resquare_turn) for a spun box, or else the
    re-centring turn (recentre_turn) when the fan asks for one."""
    radius_m = RESQUARE_RADIUS_M
    turn = resquare_turn(state.mode, box_view, params, robot)
    if turn is None:
        radius_m = params.recentre_radius_m
        offset = _offset(state, side, box_view, params, robot, box)
        corner = corner_offset_m(box, state.spacing_m)
        turn = recentre_turn(state.mode, offset, params, against_ok, corner)
    if turn is None:
        return mode_wheels(state.mode, side, params, robot, state.spacing_m)
    wheels = common_centre_turn_wheels(
        turn, side, radius_m, state.spacing_m, robot.axle_m, robot.phi_max_radps
    )
    return clamp_eq5(wheels, robot.phi_max_radps)


def pusher_wheels(
    state: FormationState,
    side: PusherSide,
    own: Pose,
    partner: Pose,
    box_view: BoxSensing | None,
    params: StrategyParams,
    robot: RobotParams,
    box: BoxSpec,
    against_ok: bool = True,
) -> WheelSpeeds:
    """This pusher's wheel speeds for the formation's mode, with formation feedback (the
    re-centring turn among it: none with ``formation_gain`` 0, the paper's open loop).
    ``against_ok``: a re-centring turn against a tracking turn is still allowed."""
    gain = params.formation_gain
    if gain <= 0.0:
        return mode_wheels(state.mode, side, params, robot, state.spacing_m)
    base = base_wheels(state, side, box_view, params, robot, box, against_ok)
    if base == STOPPED:
        return base
    left, right = (own, partner) if side == "left" else (partner, own)
    shape = state.shape if state.shape is not None else measure_shape(left, right)
    s = side_sign(side)
    ahead_m = s * shape.ahead_m  # own minus partner, along the formation's heading
    lateral_error_m = s * (shape.spacing_m - state.spacing_m) / 2.0  # + = too far left
    bias = -SPACING_GAIN_RAD_PER_M * lateral_error_m
    bias = min(max(bias, -MAX_HEADING_BIAS_RAD), MAX_HEADING_BIAS_RAD)
    # Own heading relative to the virtual robot's (the bisector) is half the difference.
    heading_error = s * shape.heading_diff_rad / 2.0 - bias  # + = turned too far left

    contact = CONTACT_SLACK if box_view is not None and box_view.in_contact else 0.0
    slow_all = min(max(gain * (ALONG_GAIN_PER_M * max(ahead_m, 0.0) + contact), 0.0), MAX_SLOW)
    slow_one = min(gain * HEADING_GAIN_PER_RAD * abs(heading_error), MAX_SLOW)
    phi_l = base.phi_l_radps * (1.0 - slow_all)
    phi_r = base.phi_r_radps * (1.0 - slow_all)
    if heading_error > 0.0:
        phi_r *= 1.0 - slow_one  # turn right: slow the right wheel
    else:
        phi_l *= 1.0 - slow_one
    return clamp_eq5(WheelSpeeds(phi_l, phi_r), robot.phi_max_radps)
