"""Where the box's face ends across a pusher's front, bracketed from the fan's range profile."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.strategy import box_edge
from agents.strategy.box_edge import (
    FRONT_HALF_ANGLE_RAD,
    box_offset_m,
    front_rays,
    outer_edge_m,
)
from agents.strategy.wheels import PusherSide
from bus_schemas.messages import BoxSensing
from bus_schemas.scenario import SensorSpec
from tests.strategy.conftest import BOX, ROBOT, SPACING
from tests.strategy.readings import mk_box

WIDE = SensorSpec(box_rays=41, box_fov_rad=2.5)  # the re-centring scenarios' fan
NOMINAL_EDGE_M = (BOX.width_m - SPACING) / 2.0  # 0.2 m beyond a pusher's centre


def face(
    side: PusherSide,
    edge_m: float,
    depth_m: float = ROBOT.radius_m,
    rays: int = WIDE.box_rays,
    fov_rad: float = WIDE.box_fov_rad,
    noise: tuple[float, ...] = (),
) -> BoxSensing:
    """The fan of a pusher behind a face square to it, ``depth_m`` ahead of its centre (its
    radius: touching), whose outer edge is ``edge_m`` to its own side and which reaches far to
    the other side, as the simulator's rays would read it (ranges from the robot's surface)."""
    increment = fov_rad / rays
    first = -fov_rad / 2.0 + increment / 2.0
    outward = 1.0 if side == "left" else -1.0
    ranges = []
    for k in range(rays):
        angle = first + k * increment
        lateral = outward * depth_m * math.tan(angle)
        reach = depth_m / math.cos(angle) - ROBOT.radius_m
        hit = abs(angle) < math.pi / 2 and lateral <= edge_m and reach < WIDE.box_range_m
        noisy = max(reach + (noise[k] if noise else 0.0), 0.0)  # clamped, as the simulator does
        ranges.append(noisy if hit else WIDE.box_range_m)
    return mk_box(first, increment, WIDE.box_range_m, ranges, True)


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize(
    ("edge_m", "width_m"), [(0.05, 0.015), (0.12, 0.02), (0.2, 0.03), (0.27, 0.045), (0.35, 0.07)]
)
def test_the_interval_brackets_the_edge_on_either_side(
    side: PusherSide, edge_m: float, width_m: float
) -> None:
    """Rays 3.5° apart: the bracket is 2.5 cm wide at the nominal edge (0.2 m), wider further
    out, where the rays meet the face ever more obliquely."""
    edge = outer_edge_m(face(side, edge_m), side, ROBOT.radius_m)
    assert edge is not None
    assert edge.lo_m <= edge_m <= edge.hi_m
    assert edge.hi_m - edge.lo_m < width_m


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from(["left", "right"]),
    st.floats(0.01, 0.4),
    st.floats(ROBOT.radius_m, ROBOT.radius_m + 0.1),
)
def test_the_interval_always_holds_the_edge(side: PusherSide, edge_m: float, depth: float) -> None:
    """Touching or a little off the face: the true edge is never outside the bracket."""
    edge = outer_edge_m(face(side, edge_m, depth), side, ROBOT.radius_m)
    assert edge is not None and edge.lo_m <= edge_m + 1e-9 and edge_m <= edge.hi_m + 1e-9


def test_a_face_past_the_fan_has_no_upper_bound_and_no_face_no_edge() -> None:
    beyond = outer_edge_m(face("left", 5.0), "left", ROBOT.radius_m)
    assert beyond is not None and beyond.hi_m == math.inf and beyond.lo_m > 0.3
    # The pusher beside the box, not behind it: nothing straight ahead, nothing to bracket.
    assert outer_edge_m(face("left", -0.05), "left", ROBOT.radius_m) is None
    empty = mk_box(-1.0, 0.05, 1.0, [1.0] * 41, False)
    assert outer_edge_m(empty, "right", ROBOT.radius_m) is None


def test_the_former_narrow_fan_cannot_see_the_edge() -> None:
    """5 rays over 60°: the nominal edge, 0.2 m out, is beyond every ray, so the face reaches
    past the fan (no upper bound) and no offset is ever sure: no re-centring with it."""
    edge = outer_edge_m(face("left", 0.2, rays=5, fov_rad=math.pi / 3), "left", ROBOT.radius_m)
    assert edge is not None and edge.hi_m == math.inf and edge.lo_m < 0.1


@pytest.mark.parametrize("slid_m", [-0.12, -0.05, 0.0, 0.05, 0.12])
def test_both_pushers_bracket_the_same_offset(slid_m: float) -> None:
    """A box slid ``slid_m`` to the left: the left pusher's edge is that much further out, the
    right pusher's that much nearer; both intervals hold the offset, in the formation's frame."""
    left = box_offset_m(
        face("left", NOMINAL_EDGE_M + slid_m), "left", ROBOT.radius_m, BOX.width_m, SPACING
    )
    right = box_offset_m(
        face("right", NOMINAL_EDGE_M - slid_m), "right", ROBOT.radius_m, BOX.width_m, SPACING
    )
    assert left is not None and right is not None
    assert left.lo_m <= slid_m <= left.hi_m
    assert right.lo_m <= slid_m <= right.hi_m


def test_the_front_is_the_rays_within_30_degrees() -> None:
    wide = face("left", 0.2)
    front = front_rays(wide)
    for k in range(len(wide.ranges_m)):
        angle = wide.angle_min_rad + k * wide.angle_increment_rad
        assert (k in front) == (abs(angle) <= FRONT_HALF_ANGLE_RAD)
    narrow = face("left", 0.2, rays=5, fov_rad=math.pi / 3)
    assert front_rays(narrow) == [0, 1, 2, 3, 4]  # the former fan is all front


def _misses(depth_m: float) -> tuple[int, int]:
    """Of 600 noisy readings (noisy_static's 2 cm range noise, seeded): how many brackets do
    not hold the true edge, and how many readings give none (face_square: the noise made
    the face look turned)."""
    rng = random.Random(12)
    misses = unread = 0
    for _ in range(300):
        noise = tuple(rng.gauss(0.0, 0.02) for _ in range(WIDE.box_rays))
        sides: tuple[tuple[PusherSide, float], ...] = (("left", 0.2), ("right", 0.26))
        for side, edge_m in sides:
            edge = outer_edge_m(face(side, edge_m, depth_m, noise=noise), side, ROBOT.radius_m)
            if edge is None:
                unread += 1
                continue
            misses += not edge.lo_m - 1e-9 <= edge_m <= edge.hi_m + 1e-9
    return misses, unread


@pytest.mark.parametrize("depth_m", [ROBOT.radius_m, ROBOT.radius_m + 0.05])
def test_under_noise_the_bracket_widens_enough_to_keep_the_edge(
    depth_m: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Touching (noisy ranges clamped at 0) or 5 cm off: the slack of DEPTH_ERRORS standard
    errors of the face's depth keeps the true edge inside the bracket, where the bare median
    depth does not in a quarter to a third of the readings (the lateral bounds scale with
    the depth by tan a ≈ 1.4 near the edge)."""
    misses, unread = _misses(depth_m)
    assert misses == 0 and unread < 60  # most readings are read, none wrongly
    monkeypatch.setattr(box_edge, "DEPTH_ERRORS", 0.0)
    assert _misses(depth_m)[0] > 100


def test_a_turned_face_gives_no_edge() -> None:
    """A face 5° off square (a box spun by a push at its corner): its edge is not a slide, so
    none is read; 1° off, it is. (The fan reads the angle to a fraction of a degree.)"""

    def turned(yaw_rad: float) -> BoxSensing:
        view = face("left", 0.2)
        ranges = []
        for k, r in enumerate(view.ranges_m):
            angle = view.angle_min_rad + k * view.angle_increment_rad
            if r >= view.range_max_m:
                ranges.append(r)
                continue
            lateral = (r + ROBOT.radius_m) * math.sin(angle)
            depth = ROBOT.radius_m + 0.02 + lateral * math.tan(yaw_rad)  # the face's line
            ranges.append(depth / math.cos(angle) - ROBOT.radius_m)
        return mk_box(view.angle_min_rad, view.angle_increment_rad, view.range_max_m, ranges, True)

    assert box_edge.face_yaw_rad(turned(math.radians(5.0)), ROBOT.radius_m) == pytest.approx(
        math.radians(5.0), abs=math.radians(0.5)
    )
    assert outer_edge_m(turned(math.radians(5.0)), "left", ROBOT.radius_m) is None
    assert outer_edge_m(turned(math.radians(1.0)), "left", ROBOT.radius_m) is not None
