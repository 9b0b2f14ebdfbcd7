"""Where the box sits across a pusher's front: its outer edge, read from the fan's range profile.

A push, an off-centre mass or a turn can slide the box sideways along the pushers' front. The
pushers' contact and docking rules read only the front of the fan (``FRONT_HALF_ANGLE_RAD``),
which meets the face at most r·tan 30° ≈ 9 cm to the side of a touching pusher, while the box's
edge is (W − D)/2 = 0.2 m beyond it: an offset is invisible there until it exceeds ~0.11 m. A
wide fan does see it: rays on the pusher's outer side hit the face up to its edge and miss
beyond, so the last hit and the first miss bracket the edge. Each pusher sees its own outer edge
(the left pusher the box's left edge, the right pusher its right one).

What comes out is an interval, not a guess: ``lo`` is where the face was seen (the last hit's
lateral position), ``hi`` where a ray at the face's depth found nothing (the first miss), so a
decision taken only when the whole interval is beyond a threshold is never wrong by more than
the sensor's noise, however coarse the fan. The fan's geometry is read from the message itself
(angle_min_rad, angle_increment_rad): no scenario setting is assumed.
"""

from __future__ import annotations

import functools
import math
import statistics
from typing import NamedTuple

from agents.strategy.wheels import PusherSide, side_sign
from bus_schemas.messages import BoxSensing

FRONT_HALF_ANGLE_RAD = math.pi / 6  # the ±30° front the contact and docking rules read
DEPTH_ERRORS = 3.0  # how many standard errors of the face's depth the bracket allows for
# Beyond this the face is not square to the pusher and no edge is read (face_square). The
# fan's slope over its ~30 hits has a standard error of ~0.9° under 2 cm range noise.
MAX_FACE_YAW_RAD = math.radians(2.0)
MEDIAN_ERROR_FACTOR = 1.25  # a median's standard error over a mean's (√(π/2)), Gaussian noise


class Interval(NamedTuple):
    lo_m: float
    hi_m: float  # math.inf: the face reaches beyond the fan's last ray


def ray_angle_rad(view: BoxSensing, k: int) -> float:
    return view.angle_min_rad + k * view.angle_increment_rad


def is_hit(view: BoxSensing, k: int) -> bool:
    return 0.0 <= view.ranges_m[k] < view.range_max_m


def front_rays(view: BoxSensing) -> list[int]:
    """The rays within ±FRONT_HALF_ANGLE_RAD of the heading (a little slack for rounding)."""
    return list(_front_rays(view.angle_min_rad, view.angle_increment_rad, len(view.ranges_m)))


# The fan's geometry is the same on every tick of a run: its front and its outer rays in
# order are worked out once (a pusher's tick asks for them several times, on 41 rays).
@functools.lru_cache(maxsize=16)
def _front_rays(start: float, step: float, n: int) -> tuple[int, ...]:
    limit = FRONT_HALF_ANGLE_RAD + 1e-9
    return tuple(k for k in range(n) if abs(start + k * step) <= limit)


@functools.lru_cache(maxsize=16)
def _outer_rays(start: float, step: float, n: int, s: int) -> tuple[tuple[float, int], ...]:
    """The rays on side ``s`` (+1 left) as (outward angle, index), from straight ahead out."""
    return tuple(
        sorted((s * (start + k * step), k) for k in range(n) if s * (start + k * step) >= -1e-9)
    )


def face_yaw_rad(view: BoxSensing, robot_radius_m: float) -> float | None:
    """The box face's angle to the pusher's heading (0: square), from a straight line through
    every hit of the fan (depth against lateral position); None with fewer than 3 hits."""
    ranges = tuple(view.ranges_m)
    return _face_yaw(
        ranges, view.angle_min_rad, view.angle_increment_rad, view.range_max_m, robot_radius_m
    )


# A pusher's tick asks for the yaw of its one reading several times (the re-squaring and the
# re-centring rules, the wheels and the contact watch): it is fitted once.
@functools.lru_cache(maxsize=16)
def _face_yaw(
    ranges: tuple[float, ...], start: float, step: float, top: float, robot_radius_m: float
) -> float | None:
    lateral: list[float] = []
    depth: list[float] = []
    for k, rho in enumerate(ranges):
        if 0.0 <= rho < top:  # is_hit, inlined: this runs on every ray of every tick
            angle, reach = start + k * step, rho + robot_radius_m
            lateral.append(reach * math.sin(angle))
            depth.append(reach * math.cos(angle))
    n = len(lateral)
    if n < 3:
        return None
    # Least squares in floats (statistics.linear_regression is exact and ~10× slower).
    mean_y, mean_x = sum(lateral) / n, sum(depth) / n
    syy = sum((y - mean_y) ** 2 for y in lateral)
    if syy <= 1e-18:  # every hit straight ahead: no slope
        return None
    sxy = sum((y - mean_y) * (x - mean_x) for y, x in zip(lateral, depth, strict=True))
    return math.atan(sxy / syy)


def face_square(view: BoxSensing, robot_radius_m: float) -> bool:
    """The face within MAX_FACE_YAW_RAD of square: only then is an edge further out a box slid
    sideways. A box yawed by a push at its corner shows an edge moved too, but turning the
    pair toward it turns the pushers with the box's spin (a push at a corner, with a tighter
    turn on top, turned the box 52° and out of the pushers' grip)."""
    yaw = face_yaw_rad(view, robot_radius_m)
    return yaw is not None and abs(yaw) <= MAX_FACE_YAW_RAD


def outer_edge_m(view: BoxSensing, side: PusherSide, robot_radius_m: float) -> Interval | None:
    """The box's outer edge (the one on this pusher's own side), as its lateral distance from
    the pusher's centre, outward positive, in the pusher's frame.

    Walks the rays from straight ahead outward: the face is the run of hits from the innermost
    outer ray; at the face's depth (the run's median, less DEPTH_ERRORS of its standard errors
    for ``lo``, more for ``hi``) the last of them gives ``lo``, the first miss after them
    ``hi``. None when the innermost outer ray does not see the box (the pusher
    is not behind the face: nothing to bracket).
    """
    s = side_sign(side)
    outer = _outer_rays(view.angle_min_rad, view.angle_increment_rad, len(view.ranges_m), s)
    if not outer or not is_hit(view, outer[0][1]) or not face_square(view, robot_radius_m):
        return None
    depths_m: list[float] = []
    last_hit, first_miss = outer[0][0], math.inf
    for angle, k in outer:
        if not is_hit(view, k):
            first_miss = angle
            break
        depths_m.append((view.ranges_m[k] + robot_radius_m) * math.cos(angle))  # from the centre
        last_hit = angle
    # The face's depth, the run's median (a ray's range noise would move one hit's lateral
    # position by σ·sin a; the median of n rays by ~1.25·σ/√n): both bounds are taken at that
    # depth. Not the mean: a touching pusher's noisy ranges are clamped at 0, so their mean
    # lies σ·0.4 behind the face, and both pushers would see the box slid outward.
    depth_m = statistics.median(depths_m)
    # How far that depth may be off: DEPTH_ERRORS standard errors of the median, from the
    # run's own spread (range noise, a face not square to the pusher). Exact ranges: none.
    spread_m = _pstdev(depths_m)
    slack_m = DEPTH_ERRORS * MEDIAN_ERROR_FACTOR * spread_m / math.sqrt(len(depths_m))
    lo_m = (depth_m - slack_m) * math.tan(last_hit)
    hi_m = math.inf if first_miss == math.inf else (depth_m + slack_m) * math.tan(first_miss)
    return Interval(lo_m, hi_m)


def _pstdev(xs: list[float]) -> float:
    """The population standard deviation, in floats (statistics.pstdev is exact and slow)."""
    if len(xs) < 2:
        return 0.0
    mean = sum(xs) / len(xs)
    return math.sqrt(sum((x - mean) ** 2 for x in xs) / len(xs))


def box_offset_m(
    view: BoxSensing, side: PusherSide, robot_radius_m: float, box_width_m: float, spacing_m: float
) -> Interval | None:
    """How far the box's centre sits to the left of where it belongs (midway between the
    pushers), as the interval this pusher's fan allows, in the formation's frame (+ = left).

    Nominally the outer edge is (W − D)/2 beyond the pusher's centre; an edge found ε further
    out on the left pusher's side means the box moved ε to the left, on the right pusher's side
    ε to the right.
    """
    edge = outer_edge_m(view, side, robot_radius_m)
    if edge is None:
        return None
    nominal_m = (box_width_m - spacing_m) / 2.0
    lo_m, hi_m = edge.lo_m - nominal_m, edge.hi_m - nominal_m
    return Interval(lo_m, hi_m) if side == "left" else Interval(-hi_m, -lo_m)
