"""Wheel speeds: the constraint of Eq. (5), the turning laws, Eq. (16), forward motion.

Differential drive (Eq. (1)): v = r(φ_r + φ_l)/2 and ω = r(φ_r − φ_l)/d, with r the wheel
radius and d the axle length. Pushers are named by side: "left" is the paper's q2 (at +y of the
box's rear edge), "right" is q3 (at −y).

Three turning laws for the pusher pair, chosen by ``StrategyParams.turn_model``:

* ``paper_eq13``: Eq. (13) exactly as printed, with r_f the distance between the pushers'
  centres (the paper's own definition). Kept for comparison only: both pushers get the same ω
  but about centres d apart, so the outer pusher runs 22 % too fast and the pair is not rigid
  (notes/strategy.md; tested in test_eq13_as_printed_is_not_rigid).
* ``rigid_pivot``: Eq. (13) with r_f := D − d (D the pushers' spacing, d the axle), the one
  reading under which the printed formula *is* a rigid rotation of the pair about the inner
  pusher's inner wheel. Rigid, but a pivot turn spins the box faster than contact friction can
  carry it (the prototype lost the box with it).
* ``common_centre`` (default): both pushers rotate with one ω about one centre at lateral
  distance R from the virtual robot. Each wheel's speed is proportional to its distance from
  that centre, the outer wheel at φ̇_MAX: φ = φ̇_MAX·(R ∓ y_wheel)/(R + D/2 + d/2). Rigid, and
  every wheel is in [0, φ̇_MAX] for R ≥ D/2 + d/2 (0.75 m here).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from enum import IntEnum
from typing import Literal, NamedTuple

from bus_schemas.scenario import RobotParams, StrategyParams

PusherSide = Literal["left", "right"]
TurnModel = Literal["common_centre", "paper_eq13", "rigid_pivot"]


class WheelSpeeds(NamedTuple):
    phi_l_radps: float
    phi_r_radps: float


STOPPED = WheelSpeeds(0.0, 0.0)


class Turn(IntEnum):
    """Turn direction, valued as the sign of ω (counter-clockwise positive)."""

    LEFT = 1
    RIGHT = -1


def side_sign(side: PusherSide) -> int:
    """+1 for the left pusher (q2, +y), −1 for the right one (q3, −y)."""
    return 1 if side == "left" else -1


# ---------------------------------------------------------------------- Eq. (1) and Eq. (5)


def body_velocity(wheels: WheelSpeeds, robot: RobotParams) -> tuple[float, float]:
    """(v [m/s], ω [rad/s]) of a differential-drive robot, Eq. (1)."""
    r = robot.wheel_radius_m
    v = r * (wheels.phi_r_radps + wheels.phi_l_radps) / 2.0
    omega = r * (wheels.phi_r_radps - wheels.phi_l_radps) / robot.axle_m
    return v, omega


def satisfies_eq5(wheels: WheelSpeeds, phi_max_radps: float) -> bool:
    """Eq. (5): every wheel in [0, φ̇_MAX] (and finite)."""
    return all(
        math.isfinite(phi) and 0.0 <= phi <= phi_max_radps
        for phi in (wheels.phi_l_radps, wheels.phi_r_radps)
    )


def clamp_eq5(wheels: WheelSpeeds, phi_max_radps: float) -> WheelSpeeds:
    """The nearest speeds that satisfy Eq. (5); a non-finite speed becomes 0 (fail safe)."""

    def clamp(phi: float) -> float:
        return min(max(phi, 0.0), phi_max_radps) if math.isfinite(phi) else 0.0

    return WheelSpeeds(clamp(wheels.phi_l_radps), clamp(wheels.phi_r_radps))


def forward_wheels(phi_max_radps: float) -> WheelSpeeds:
    """'Forward': both wheels equal (the paper), at φ̇_MAX, the formation's cruise speed."""
    return WheelSpeeds(phi_max_radps, phi_max_radps)


# ---------------------------------------------------------------------- Eq. (13) and variants


def eq13_turn_wheels(
    turn: Turn, side: PusherSide, rf_m: float, axle_m: float, phi_max_radps: float
) -> WheelSpeeds:
    """Eq. (13) literally: TurnR gives q2 (left) [φ_MAX, φ_MAX(r_f+d)/(r_f+2d)] and q3 (right)
    [φ_MAX·d/(r_f+2d), 0]; TurnL is the mirror image. Returned as (φ_l, φ_r) of ``side``."""
    d = axle_m
    fast = phi_max_radps * (rf_m + d) / (rf_m + 2.0 * d)
    slow = phi_max_radps * d / (rf_m + 2.0 * d)
    outer = (turn is Turn.RIGHT) == (side == "left")
    if turn is Turn.RIGHT:
        return WheelSpeeds(phi_max_radps, fast) if outer else WheelSpeeds(slow, 0.0)
    return WheelSpeeds(fast, phi_max_radps) if outer else WheelSpeeds(0.0, slow)


def rigid_pivot_turn_wheels(
    turn: Turn, side: PusherSide, spacing_m: float, axle_m: float, phi_max_radps: float
) -> WheelSpeeds:
    """Eq. (13) read with r_f := D − d: wheels φ_MAX·{0, d, D, D+d}/(D+d), a rigid pivot about
    the inner pusher's inner wheel. (With r_f = D the pushers' turning centres are d apart.)"""
    return eq13_turn_wheels(turn, side, spacing_m - axle_m, axle_m, phi_max_radps)


def common_centre_turn_wheels(
    turn: Turn,
    side: PusherSide,
    radius_m: float,
    spacing_m: float,
    axle_m: float,
    phi_max_radps: float,
) -> WheelSpeeds:
    """Both pushers turn with the same ω about one centre at lateral distance R from the virtual
    robot, on the turning side. A wheel at lateral offset y_w (virtual frame) runs at
    φ_MAX·(R − s·y_w)/(R + D/2 + d/2) with s = +1 for TurnL, −1 for TurnR: the wheel speed is
    proportional to its distance from the centre, so all four points share one ω."""
    y_pusher = side_sign(side) * spacing_m / 2.0
    return common_centre_wheels_at(turn, y_pusher, radius_m, spacing_m, axle_m, phi_max_radps)


def common_centre_wheels_at(
    turn: Turn,
    y_pusher_m: float,
    radius_m: float,
    spacing_m: float,
    axle_m: float,
    phi_max_radps: float,
) -> WheelSpeeds:
    """The common-centre turn of a pusher at lateral offset ``y_pusher_m`` from the virtual
    robot (k pushers: :func:`station_offset_m`), in a formation whose outer pushers are
    ``spacing_m`` apart: the same Eq. (13)-family law with the spacing term per pusher. The
    outermost wheel (at D/2 + d/2) runs at φ̇_MAX, so every wheel of every pusher between the
    outer two is in [0, φ̇_MAX] for R ≥ D/2 + d/2."""
    s = int(turn)
    outer_m = radius_m + spacing_m / 2.0 + axle_m / 2.0
    y_left_wheel = y_pusher_m + axle_m / 2.0
    y_right_wheel = y_pusher_m - axle_m / 2.0
    return WheelSpeeds(
        phi_max_radps * (radius_m - s * y_left_wheel) / outer_m,
        phi_max_radps * (radius_m - s * y_right_wheel) / outer_m,
    )


def station_offset_m(slot: int, pushers: int, spacing_m: float) -> float:
    """Pusher ``slot`` of ``pushers`` (1 = the left, +y): its lateral offset from the virtual
    robot (the centroid), the stations spaced evenly along the rear face from +D/2 to −D/2
    (agents/roles/stations.py places them so). k = 2: ±D/2, the pair's exactly."""
    if pushers < 2 or not 1 <= slot <= pushers:
        raise ValueError(f"no pusher {slot} of {pushers}")
    if slot == 1:
        return spacing_m / 2.0
    if slot == pushers:
        return -spacing_m / 2.0
    return spacing_m / 2.0 - (slot - 1) * spacing_m / (pushers - 1)


def min_common_centre_radius_m(spacing_m: float, axle_m: float) -> float:
    """The smallest R for which the innermost wheel is not asked to run backwards."""
    return spacing_m / 2.0 + axle_m / 2.0


def turn_wheels(
    turn: Turn,
    side: PusherSide,
    params: StrategyParams,
    robot: RobotParams,
    spacing_m: float,
    *,
    tracking: bool = False,
) -> WheelSpeeds:
    """The selected turning law for one pusher (also used for Eq. (15) heading tracking,
    as the paper prescribes: 'this turning velocity is also the velocity ... in destination
    tracking'; ``tracking`` selects the tracking radius of a common-centre turn, see
    :func:`tracking_turn_radius_m`). Always satisfies Eq. (5) (clamped as a last resort,
    e.g. R < D/2 + d/2)."""
    phi_max, d = robot.phi_max_radps, robot.axle_m
    model: TurnModel = params.turn_model
    if model == "paper_eq13":
        wheels = eq13_turn_wheels(turn, side, spacing_m, d, phi_max)
    elif model == "rigid_pivot":
        wheels = rigid_pivot_turn_wheels(turn, side, spacing_m, d, phi_max)
    else:
        radius = params.track_turn_radius_m if tracking else params.turn_radius_m
        wheels = common_centre_turn_wheels(turn, side, radius, spacing_m, d, phi_max)
    return clamp_eq5(wheels, phi_max)


def turn_radius_about_virtual_m(
    params: StrategyParams, robot: RobotParams, spacing_m: float
) -> float:
    """Lateral distance of the pair's turning centre from the virtual robot, per turn model.

    common_centre: R. rigid_pivot: the inner pusher's inner wheel, D/2 + d/2. paper_eq13 has no
    single centre; the outer pusher's, which sets where the box sweeps, is used: its centre is at
    r_f + 1.5d from itself, i.e. r_f + 1.5d − D/2 from the virtual robot.
    """
    d = robot.axle_m
    if params.turn_model == "common_centre":
        return params.turn_radius_m
    if params.turn_model == "rigid_pivot":
        return spacing_m / 2.0 + d / 2.0
    return spacing_m + 1.5 * d - spacing_m / 2.0


def tracking_turn_radius_m(params: StrategyParams, robot: RobotParams, spacing_m: float) -> float:
    """The turning centre's lateral distance from the virtual robot in an Eq. (15) tracking
    turn: ``track_turn_radius_m`` for a common-centre turn, else as an avoidance turn.

    *Why wider than an avoidance turn:* in a common-centre turn of radius R the box's centre,
    x_b = 0.55 m ahead of the pushers' axle line, moves atan(x_b/R) off the pushers' heading,
    so the floor's drag on the box has a sideways part that only pusher–box friction holds. At
    R = 3 m (10.4°) a heavy box, one whose centre of mass is off to one side, or one on a rough
    floor slides outward along the pushers through a long turn and stays there: 0.15 m in the
    70° start turn of paper_static_heavy seed 4, a mean deviation of 16 mm. At 3.5 m (8.9°)
    it slides 1.3 mm's worth, at 4 m (7.8°) it holds (0.1 mm) but a U-turn to a destination
    behind takes 11 s longer than at 3 m (5 s at 3.5 m). Avoidance turns keep
    ``turn_radius_m``: they are short, and a wider one would widen every detour.
    """
    if params.turn_model == "common_centre":
        return params.track_turn_radius_m
    return turn_radius_about_virtual_m(params, robot, spacing_m)


# ---------------------------------------------------------------------- Eq. (16)


def eq16_virtual_speed(
    turning: bool, q2: WheelSpeeds, q3: WheelSpeeds, wheel_radius_m: float
) -> float:
    """Eq. (16): v_vir = r/2·(φ_r2 + φ_l2) in Forward (= the same for q3), and
    r/4·(φ_r2 + φ_l2 + φ_r3 + φ_l3) in TurnR/TurnL."""
    r = wheel_radius_m
    if not turning:
        return r / 2.0 * (q2.phi_r_radps + q2.phi_l_radps)
    return r / 4.0 * (q2.phi_r_radps + q2.phi_l_radps + q3.phi_r_radps + q3.phi_l_radps)


def eq16_virtual_speed_k(
    turning: bool, pushers: Sequence[WheelSpeeds], wheel_radius_m: float
) -> float:
    """Eq. (16) for k ≥ 2 pushers (from the left): in Forward the first's speed (all equal),
    in a turn r/(2k)·Σ(φ_r + φ_l), the speed of their centroid (v is linear in the offset in
    a common-centre turn). k = 2 is :func:`eq16_virtual_speed`, summed in its order."""
    r = wheel_radius_m
    first = pushers[0]
    if not turning:
        return r / 2.0 * (first.phi_r_radps + first.phi_l_radps)
    total = sum(phi for wheels in pushers for phi in (wheels.phi_r_radps, wheels.phi_l_radps))
    return r / (2.0 * len(pushers)) * total
