"""k ≥ 2 pushers behind one box (issue 14): the slots, and the wheels of a pusher between the
outer two.

Pusher i of k stands at slot i, numbered from the box's left (+y) to its right (−y); the slots
are spaced evenly along the rear face (wheels.station_offset_m), so that the outer two, slot 1
and slot k, are the paper's q2 and q3 at the formation's spacing D, and the virtual robot is
the centroid of all k (geometry.centroid_robot; for an even line the outer pair's midpoint too).

*Why the outer pair carries the shape:* every pusher steps the same formation state from the
same snapshot (all k poses of one tick, the perception all k hold), and the shape the
formation feedback holds — along-track offset, heading difference, spacing — is the outer
pair's, filtered as with two (formation.ShapeEstimate). The outer pushers therefore run the
pair's law unchanged (pusher.pusher_wheels with the other outer pusher as partner: k = 2 is
today's law, bit for bit). A pusher between them holds its own station on the line the outer
two span: its turn is the same common-centre turn with its own lateral offset in the spacing
term (Eq. (13)-family, wheels.common_centre_wheels_at), and its feedback slows wheels only (Eq.
(5) by construction), with the pair's gains: along-track ahead of the line, heading against
the virtual robot's, lateral off its station.

Not done for an inner pusher: the re-centring turn (its fan sees no edge of a wide box; a
scenario with k > 2 may not ask for it, scenario_checks) and the shape filter (its offset is
measured afresh each tick from one snapshot: the shipped k-pusher scenario has no pose noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agents.strategy.formation import FormationState
from agents.strategy.geometry import Point, Pose, to_local, virtual_robot
from agents.strategy.modes import Mode
from agents.strategy.pusher import (
    ALONG_GAIN_PER_M,
    CONTACT_SLACK,
    HEADING_GAIN_PER_RAD,
    MAX_HEADING_BIAS_RAD,
    MAX_SLOW,
    SPACING_GAIN_RAD_PER_M,
)
from agents.strategy.wheels import (
    STOPPED,
    PusherSide,
    Turn,
    WheelSpeeds,
    clamp_eq5,
    common_centre_wheels_at,
    forward_wheels,
    station_offset_m,
    tracking_turn_radius_m,
    turn_radius_about_virtual_m,
)
from bus_schemas.geometry import wrap_angle
from bus_schemas.messages import BoxSensing
from bus_schemas.scenario import RobotParams, StrategyParams


def outer_side(slot: int, pushers: int) -> PusherSide | None:
    """The side of an outer pusher (slot 1: left, slot k: right); None between them."""
    if slot == 1:
        return "left"
    if slot == pushers:
        return "right"
    return None


def _turn_of(mode: Mode) -> tuple[Turn, bool] | None:
    """A turning mode's direction and whether it is an Eq. (15) tracking turn."""
    turns = {
        Mode.TRACK_TURN_L: (Turn.LEFT, True),
        Mode.TRACK_TURN_R: (Turn.RIGHT, True),
        Mode.AVOID_TURN_L: (Turn.LEFT, False),
        Mode.AVOID_TURN_R: (Turn.RIGHT, False),
    }
    return turns.get(mode)


def inner_mode_wheels(
    mode: Mode,
    offset_m: float,
    params: StrategyParams,
    robot: RobotParams,
    spacing_m: float,
) -> WheelSpeeds:
    """The open-loop law of a mode for a pusher at lateral offset ``offset_m``: Forward (all k
    equal), the outer pair's turn about the same centre with its own offset, or stop."""
    if mode in (Mode.TRACK_FORWARD, Mode.AVOID_APPROACH, Mode.AVOID_PASS):
        return forward_wheels(robot.phi_max_radps)
    turning = _turn_of(mode)
    if turning is None:
        return STOPPED
    turn, tracking = turning
    radius = (
        tracking_turn_radius_m(params, robot, spacing_m)
        if tracking
        else turn_radius_about_virtual_m(params, robot, spacing_m)
    )
    wheels = common_centre_wheels_at(
        turn, offset_m, radius, spacing_m, robot.axle_m, robot.phi_max_radps
    )
    return clamp_eq5(wheels, robot.phi_max_radps)


@dataclass(frozen=True, slots=True)
class StationError:
    """Where a pusher between the outer two is against its station, in the outer pair's
    virtual frame (their midpoint, their bisector)."""

    ahead_m: float  # ahead of the outer pair's line
    lateral_m: float  # + = left of its station
    heading_rad: float  # + = turned left of the virtual heading


def station_error(own: Pose, left: Pose, right: Pose, offset_m: float) -> StationError:
    """``own`` (pusher between) against its station at ``offset_m`` on the line through the
    outer pushers ``left`` and ``right`` (poses of one tick)."""
    line = virtual_robot(left, right)
    local = to_local(line, Point(x_m=own.x_m, y_m=own.y_m))
    return StationError(local.x_m, local.y_m - offset_m, wrap_angle(own.theta_rad - line.theta_rad))


def inner_pusher_wheels(
    state: FormationState,
    slot: int,
    pushers: int,
    error: StationError | None,
    box_view: BoxSensing | None,
    params: StrategyParams,
    robot: RobotParams,
) -> WheelSpeeds:
    """The wheels of pusher ``slot`` of ``pushers`` (between the outer two): the mode's law at
    its offset, slowed (never sped up) to hold its station (``error``; None: no snapshot of
    all three yet, the law alone). The gains are the pair's (pusher.py): being ``a`` ahead of
    the line is what an outer pusher 2a ahead of its partner is, so it is counted twice."""
    offset = station_offset_m(slot, pushers, state.spacing_m)
    base = inner_mode_wheels(state.mode, offset, params, robot, state.spacing_m)
    gain = params.formation_gain
    if gain <= 0.0 or base == STOPPED or error is None:
        return base
    bias = -SPACING_GAIN_RAD_PER_M * error.lateral_m
    bias = min(max(bias, -MAX_HEADING_BIAS_RAD), MAX_HEADING_BIAS_RAD)
    heading_error = error.heading_rad - bias  # + = turned too far left
    contact = CONTACT_SLACK if box_view is not None and box_view.in_contact else 0.0
    ahead_m = 2.0 * error.ahead_m
    slow_all = min(max(gain * (ALONG_GAIN_PER_M * max(ahead_m, 0.0) + contact), 0.0), MAX_SLOW)
    slow_one = min(gain * HEADING_GAIN_PER_RAD * abs(heading_error), MAX_SLOW)
    phi_l = base.phi_l_radps * (1.0 - slow_all)
    phi_r = base.phi_r_radps * (1.0 - slow_all)
    if heading_error > 0.0:
        phi_r *= 1.0 - slow_one
    else:
        phi_l *= 1.0 - slow_one
    if not (math.isfinite(phi_l) and math.isfinite(phi_r)):
        return STOPPED
    return clamp_eq5(WheelSpeeds(phi_l, phi_r), robot.phi_max_radps)
