"""Behaviour of the pymunk world: motion, contacts, sensors, limits, determinism, noise."""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import pytest

import sim.world as world_module
from bus_schemas import messages as m
from bus_schemas.scenario import Scenario, ScenarioError, SensorSpec, checked, load
from sim.world import World

# The readings are the contract's messages; what the simulator stamps on them means nothing here.
H = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)

PHI_MAX = 8.0
SPEED_MPS = 0.4  # r·φ̇_MAX with the default 0.05 m wheels
PUSHERS = ("pusher_l", "pusher_r")
# Starting from rest, a robot accelerates at its traction limit μ·g (0.6 × 9.81 m/s²), so over
# a run at top speed it falls behind v·t by v²/(2μg), and it coasts that far when stopped.
SPEED_UP_LAG_M = SPEED_MPS**2 / (2 * 0.6 * 9.81)


def make_scenario(**tables: Any) -> Scenario:
    """The paper's start (box at the origin, robots at their postures), no obstacles, overridden.

    Checked as a scenario file is (bus_schemas/scenario_checks.py): every world a test builds
    is one the launcher would accept."""
    base: dict[str, Any] = {
        "name": "test",
        "truck": {"x_m": 5.0, "y_m": 15.0},
        "robots": {
            "watcher": {"x_m": 1.5, "y_m": 0.0},
            "pusher_l": {"x_m": -0.55, "y_m": 0.6},
            "pusher_r": {"x_m": -0.55, "y_m": -0.6},
        },
    }
    return checked(msgspec.convert(_merged(base, tables), Scenario), "make_scenario")


def _merged(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def square(x_m: float, y_m: float, size_m: float) -> dict[str, float]:
    return {"x_m": x_m, "y_m": y_m, "width_m": size_m, "height_m": size_m}


def run(world: World, seconds: float) -> None:
    for _ in range(round(seconds * world.scenario.sim.control_hz)):
        world.advance()


def push(world: World, phi_l: float = PHI_MAX, phi_r: float = PHI_MAX) -> None:
    for pusher in PUSHERS:
        world.set_wheels(pusher, phi_l, phi_r)


# ---------------------------------------------------------------------- motion and contact


def test_straight_push_keeps_the_box_straight_and_moves_it() -> None:
    world = World(make_scenario(), seed=0)
    push(world)
    run(world, 5.0)
    truth = world.truth()
    assert truth.box.x_m > 0.9 * SPEED_MPS * 5.0
    assert abs(truth.box.y_m) < 0.01
    assert abs(truth.box.theta_rad) < math.radians(0.5)
    assert all(robot.box_contact for robot in truth.robots if robot.name in PUSHERS)


def test_uneven_push_yaws_the_box() -> None:
    # The counterpart of the straight push: shows that test's yaw bound can fail.
    world = World(make_scenario(), seed=0)
    world.set_wheels("pusher_l", PHI_MAX, PHI_MAX)
    world.set_wheels("pusher_r", 0.9 * PHI_MAX, 0.9 * PHI_MAX)
    run(world, 5.0)
    assert world.truth().box.theta_rad < -math.radians(2.0)


def test_box_stops_within_a_few_centimetres_after_the_pushers_stop() -> None:
    world = World(make_scenario(), seed=0)
    push(world)
    run(world, 3.0)
    at_stop = world.truth().box
    for pusher in PUSHERS:
        world.stop(pusher)
    run(world, 1.0)
    settled = world.truth().box
    run(world, 1.0)
    later = world.truth().box
    # Coulomb friction: the box coasts v²/(2μg) = 5.4 cm from 0.4 m/s on μ = 0.15, then halts.
    slide = math.hypot(settled.x_m - at_stop.x_m, settled.y_m - at_stop.y_m)
    assert slide == pytest.approx(SPEED_MPS**2 / (2 * 0.15 * 9.81), rel=0.15)
    assert math.hypot(later.x_m - settled.x_m, later.y_m - settled.y_m) < 1e-6


def test_robot_speed_and_turn_rate_follow_the_wheels() -> None:
    world = World(make_scenario(), seed=0)
    world.set_wheels("watcher", PHI_MAX, PHI_MAX)
    run(world, 1.0)
    expected = 1.5 + SPEED_MPS - SPEED_UP_LAG_M
    assert world.truth().robots[0].pose.x_m == pytest.approx(expected, abs=1e-3)
    # One wheel still: a pivot about it at ω = r·φ̇/d.
    world.set_wheels("watcher", 0.0, PHI_MAX)
    run(world, 0.5)  # let the traction-limited change of motion settle
    before = world.truth().robots[0].pose.theta_rad
    run(world, 0.5)
    turned = world.truth().robots[0].pose.theta_rad - before
    assert turned == pytest.approx(0.05 * PHI_MAX / 0.30 * 0.5, rel=1e-3)


def test_coordinated_arc_turns_the_box_with_the_formation() -> None:
    # Common-centre turn (notes/strategy.md): both pushers at the same ω about a centre 3 m to
    # the left of their midpoint; each wheel runs at Ω·(R − lateral offset).
    radius, half_axle, omega = 3.0, 0.15, SPEED_MPS / (3.0 + 0.6 + 0.15)
    for_duration_s = 8.0
    world = World(make_scenario(), seed=0)
    for pusher, lateral in (("pusher_l", 0.6), ("pusher_r", -0.6)):
        phi_left = omega * (radius - (lateral + half_axle)) / 0.05
        phi_right = omega * (radius - (lateral - half_axle)) / 0.05
        world.set_wheels(pusher, phi_left, phi_right)
    run(world, for_duration_s)
    truth = world.truth()
    turned = omega * for_duration_s
    assert truth.robots[1].pose.theta_rad == pytest.approx(turned, abs=math.radians(1.0))
    # The box turns with the pair (its yaw within 1.5° of theirs) and both keep touching it.
    assert truth.box.theta_rad == pytest.approx(
        truth.robots[1].pose.theta_rad, abs=math.radians(1.5)
    )
    assert truth.robots[1].box_contact and truth.robots[2].box_contact
    assert world.wheel_limit_violations == 0


def test_watcher_passes_through_the_box_but_not_an_obstacle() -> None:
    scenario = make_scenario(
        robots={"watcher": {"x_m": -1.5, "y_m": 0.0}}, obstacles=[square(2.5, 0.0, 1.0)]
    )
    world = World(scenario, seed=0)
    world.set_wheels("watcher", PHI_MAX, PHI_MAX)
    run(world, 12.0)
    truth = world.truth()
    watcher = truth.robots[0].pose
    assert watcher.x_m > 0.4  # crossed the box (which spans x ∈ [-0.4, 0.4])
    assert watcher.x_m < 2.0 - 0.15 + 0.005  # stopped at the obstacle's face
    assert truth.box == m.Pose2(x_m=0.0, y_m=0.0, theta_rad=0.0)  # the box never felt it
    assert world.obstacle_collisions == 1
    assert [(e.body, e.obstacle_index) for e in world.take_collision_events()] == [("watcher", 0)]
    assert world.take_collision_events() == []


def test_pushers_do_not_pass_through_each_other() -> None:
    scenario = make_scenario(
        robots={
            "pusher_l": {"x_m": -3.0, "y_m": 0.5, "theta_rad": -math.pi / 2},
            "pusher_r": {"x_m": -3.0, "y_m": -0.5, "theta_rad": math.pi / 2},
        }
    )
    world = World(scenario, seed=0)
    push(world)
    run(world, 3.0)
    left, right = world.truth().robots[1].pose, world.truth().robots[2].pose
    # Head-on they stall, each on its own side; passing through, each would end 0.7 m across.
    assert left.y_m - right.y_m > 2 * 0.15 - 0.01


def test_pushing_the_box_into_an_obstacle_counts_a_collision() -> None:
    off_route, on_route = square(1.5, 3.0, 0.6), square(1.5, 0.0, 0.6)
    scenario = make_scenario(
        obstacles=[off_route, on_route], robots={"watcher": {"x_m": 1.5, "y_m": -3.0}}
    )
    world = World(scenario, seed=0)
    push(world)
    run(world, 4.0)
    assert world.truth().box.x_m < 1.2 - 0.4 + 0.01  # held at the obstacle's face
    assert world.obstacle_collisions >= 1
    events = world.take_collision_events()
    assert events[0].body == "box"
    assert events[0].obstacle_index == 1
    assert 1 <= events[0].tick <= world.tick


def test_no_collision_is_counted_on_a_free_route() -> None:
    world = World(make_scenario(obstacles=[square(1.5, 3.0, 0.6)]), seed=0)
    push(world)
    world.set_wheels("watcher", PHI_MAX, PHI_MAX)
    run(world, 4.0)
    assert world.obstacle_collisions == 0


def test_box_contact_begins_and_ends() -> None:
    world = World(make_scenario(), seed=0)
    world.advance()
    assert not world.box_sensing("pusher_l", H).in_contact
    push(world)
    run(world, 0.5)
    assert world.box_sensing("pusher_l", H).in_contact
    for pusher in PUSHERS:  # the box coasts ~5 cm on, the pushers ~1 cm: contact ends
        world.stop(pusher)
    run(world, 1.0)
    assert not world.box_sensing("pusher_l", H).in_contact
    assert not world.truth().robots[1].box_contact


@pytest.mark.parametrize(
    "tables",
    [
        {"box": {"mass_kg": 0.1}},
        {"box": {"mass_kg": 10000.0}},
        {"robot": {"mass_kg": 0.5}},
        {"robot": {"mass_kg": 1000.0}},
        {"box": {"mass_kg": 0.1}, "robot": {"mass_kg": 1000.0}},  # the largest mass ratios
        {"box": {"mass_kg": 10000.0}, "robot": {"mass_kg": 0.5}},
        {"box": {"ground_mu": 2.0, "friction": 2.0}, "robot": {"traction_mu": 2.0}},
        {"box": {"ground_mu": 0.0, "friction": 0.0}, "robot": {"traction_mu": 0.0}},
    ],
    ids=str,
)
def test_the_physics_stays_finite_at_the_ends_of_the_bounds(tables: dict[str, Any]) -> None:
    """The scenario bounds (bus_schemas/scenario.py) keep the solver finite: the extremes of
    masses and friction push for 5 s and every body is still where the bus can say it is."""
    world = World(make_scenario(**tables), seed=0)
    push(world)
    world.set_wheels("watcher", PHI_MAX, PHI_MAX)
    for _ in range(50):
        world.advance()
        assert world.divergence() is None


# ---------------------------------------------------------------------- wheel limits


@pytest.mark.parametrize(
    ("phi_l", "phi_r", "violations"),
    [
        (0.0, 0.0, 0),
        (PHI_MAX, PHI_MAX, 0),
        (PHI_MAX + 1e-12, -1e-12, 0),  # rounding is not a violation
        (-0.1, 4.0, 1),
        (4.0, PHI_MAX + 0.1, 1),
        (-1.0, 100.0, 1),  # one command, counted once
        (math.nan, 4.0, 1),
        (4.0, math.inf, 1),
    ],
)
def test_wheel_limit_violations_are_counted_per_command(
    phi_l: float, phi_r: float, violations: int
) -> None:
    world = World(make_scenario(), seed=0)
    world.set_wheels("watcher", phi_l, phi_r)
    assert world.wheel_limit_violations == violations


def test_commands_are_clamped_as_hardware_would() -> None:
    world = World(make_scenario(), seed=0)
    world.set_wheels("watcher", -PHI_MAX, -PHI_MAX)  # no reverse: stays put
    run(world, 1.0)
    assert world.truth().robots[0].pose.x_m == pytest.approx(1.5, abs=1e-9)
    world.set_wheels("watcher", 10 * PHI_MAX, 10 * PHI_MAX)  # saturates at φ̇_MAX
    run(world, 1.0)
    at_top_speed = 1.5 + SPEED_MPS - SPEED_UP_LAG_M
    assert world.truth().robots[0].pose.x_m == pytest.approx(at_top_speed, abs=1e-3)
    world.set_wheels("watcher", math.nan, math.nan)  # treated as 0
    run(world, 1.0)
    coasted = at_top_speed + SPEED_UP_LAG_M
    assert world.truth().robots[0].pose.x_m == pytest.approx(coasted, abs=1e-3)
    assert world.wheel_limit_violations == 3


def test_stop_halts_the_robot_and_is_not_a_violation() -> None:
    world = World(make_scenario(), seed=0)
    world.set_wheels("watcher", PHI_MAX, PHI_MAX)
    run(world, 1.0)
    world.stop("watcher")
    stopped_at = world.truth().robots[0].pose.x_m
    run(world, 1.0)
    assert world.truth().robots[0].pose.x_m == pytest.approx(stopped_at + SPEED_UP_LAG_M, abs=1e-3)
    assert world.wheel_limit_violations == 0


def test_unknown_robot_is_refused() -> None:
    world = World(make_scenario(), seed=0)
    with pytest.raises(KeyError, match="unknown robot 'pusher_x'"):
        world.set_wheels("pusher_x", 1.0, 1.0)


# ---------------------------------------------------------------------- clock and truck


def test_clock_counts_ticks_in_integer_nanoseconds() -> None:
    world = World(make_scenario(sim={"physics_hz": 240, "control_hz": 20}), seed=0)
    assert world.control_period_ns == 50_000_000
    assert world.substeps == 12
    run(world, 3.0)
    assert world.tick == 60
    assert world.sim_time_ns == 3_000_000_000


def test_truck_moves_at_its_constant_velocity() -> None:
    world = World(make_scenario(truck={"vx_mps": 0.1, "vy_mps": -0.05}), seed=0)
    run(world, 10.0)
    truck = world.truth().truck
    assert truck.x_m == pytest.approx(5.0 + 1.0, abs=1e-9)
    assert truck.y_m == pytest.approx(15.0 - 0.5, abs=1e-9)


def test_goal_is_the_box_centre_within_goal_distance_of_the_truck() -> None:
    far = World(make_scenario(), seed=0)
    assert far.distance_to_goal_m() == pytest.approx(math.hypot(5.0, 15.0))
    assert not far.goal_reached()
    # No world starts delivered (the scenario checks refuse it): the truck drives to the box.
    # In 10 s at -1 m/s in y it comes from (x, 10.7) to (x, 0.7).
    near = World(make_scenario(truck={"x_m": 0.6, "y_m": 10.7, "vy_mps": -1.0}), seed=0)
    assert not near.goal_reached()
    run(near, 10.0)
    assert near.distance_to_goal_m() == pytest.approx(math.hypot(0.6, 0.7))
    assert near.goal_reached()
    beside = World(make_scenario(truck={"x_m": 0.8, "y_m": 10.7, "vy_mps": -1.0}), seed=0)
    run(beside, 10.0)
    assert beside.distance_to_goal_m() == pytest.approx(math.hypot(0.8, 0.7))
    assert not beside.goal_reached()


def test_obstacle_polygons_are_the_world_frame_corners() -> None:
    rotated = {"x_m": 2.0, "y_m": 4.0, "width_m": 2.0, "height_m": 1.0, "theta_rad": math.pi / 2}
    triangle = {"vertices": [[5.0, 0.0], [6.0, 0.0], [5.0, 1.0]]}
    world = World(make_scenario(obstacles=[rotated, triangle]), seed=0)
    first, second = world.obstacle_polygons()
    assert sorted((round(x, 9), round(y, 9)) for x, y in first) == [
        (1.5, 3.0),
        (1.5, 5.0),
        (2.5, 3.0),
        (2.5, 5.0),
    ]
    assert sorted(second) == [(5.0, 0.0), (5.0, 1.0), (6.0, 0.0)]


# ---------------------------------------------------------------------- lidar


def lidar_world(theta_rad: float = 0.0, **tables: Any) -> World:
    """The watcher at the origin region, far from the box, a 1 m square 2.5 m ahead of it."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    scenario = make_scenario(
        robots={"watcher": {"x_m": 10.0, "y_m": 10.0, "theta_rad": theta_rad}},
        obstacles=[square(10.0 + 3.0 * c, 10.0 + 3.0 * s, 1.0)],
        **tables,
    )
    return World(scenario, seed=0)


@pytest.mark.parametrize("theta_rad", [0.0, math.pi / 2])
def test_lidar_ranges_match_the_distance_to_the_obstacle_face(theta_rad: float) -> None:
    world = lidar_world(theta_rad)
    scan = world.lidar("watcher", H)
    n = len(scan.ranges_m)
    assert n == 72
    assert scan.angle_min_rad == pytest.approx(-math.pi)
    assert scan.angle_increment_rad == pytest.approx(2 * math.pi / 72)
    ahead = n // 2  # the ray at angle 0 in the robot frame
    for k in range(ahead - 2, ahead + 3):  # ±10°: all these rays hit the near face at 2.5 m
        angle = scan.angle_min_rad + k * scan.angle_increment_rad
        assert scan.ranges_m[k] == pytest.approx(2.5 / math.cos(angle), abs=1e-6)
    misses = [r for k, r in enumerate(scan.ranges_m) if abs(k - ahead) > 5]
    assert misses == [scan.range_max_m] * len(misses)


def test_lidar_sees_obstacles_only() -> None:
    # The box and both pushers within range of the watcher, no obstacles: a blank scan.
    world = World(make_scenario(), seed=0)
    scan = world.lidar("watcher", H)
    assert scan.ranges_m == [world.scenario.sensors.lidar_range_m] * 72


def test_lidar_culling_is_exact(monkeypatch: pytest.MonkeyPatch) -> None:
    """Casting only the rays that can meet an obstacle gives what casting every ray gives."""
    obstacles = [square(3.0, 1.0, 0.8), {"vertices": [[-2.0, -2.0], [2.0, -2.5], [0.0, -3.0]]}]
    # The box and the pushers out of the way (the lidar does not see them): the watcher's
    # poses are a grid round the obstacles, those that would start on an obstacle left out.
    box = {"x_m": -8.0, "y_m": 8.0}
    pushers = {"pusher_l": {"x_m": -8.55, "y_m": 8.6}, "pusher_r": {"x_m": -8.55, "y_m": 7.4}}
    worlds = []
    for x, y, theta in [
        (x * 0.7, y * 0.9, t * 0.8) for x in range(-3, 6) for y in range(-3, 4) for t in (0, 3)
    ]:
        robots = {**pushers, "watcher": {"x_m": x, "y_m": y, "theta_rad": theta}}
        with contextlib.suppress(ScenarioError):
            worlds.append(make_scenario(box=box, robots=robots, obstacles=obstacles))
    # Of 2 × 63 poses 2 × 6 start on an obstacle; 2 × 9 of the rest lie inside an obstacle's
    # bounding circle, where culling casts every ray.
    assert len(worlds) == 2 * 57

    def scans() -> list[list[float]]:
        return [World(scenario, seed=0).lidar("watcher", H).ranges_m for scenario in worlds]

    culled = scans()
    monkeypatch.setattr(World, "_lidar_candidates", lambda self, *_: set(range(72)))
    assert culled == scans()
    assert any(r < 5.0 for scan in culled for r in scan)  # the poses do see obstacles


# ---------------------------------------------------------------------- box sensing


def pusher_behind_box(gap_m: float, theta_rad: float = 0.0, **tables: Any) -> World:
    robots = {"pusher_l": {"x_m": -0.4 - 0.15 - gap_m, "y_m": 0.0, "theta_rad": theta_rad}}
    robots["pusher_r"] = {"x_m": -3.0, "y_m": -3.0}
    return World(make_scenario(robots=robots, **tables), seed=0)


def test_box_sensing_sees_the_box_ahead_at_its_surface_distance() -> None:
    reading = pusher_behind_box(0.5).box_sensing("pusher_l", H)
    fan = SensorSpec()
    assert len(reading.ranges_m) == fan.box_rays
    increment = fan.box_fov_rad / fan.box_rays
    assert reading.angle_min_rad == pytest.approx(-fan.box_fov_rad / 2 + increment / 2)
    hits = 0
    for k, r in enumerate(reading.ranges_m):
        angle = reading.angle_min_rad + k * reading.angle_increment_rad
        to_face = (0.5 + 0.15) / math.cos(angle) - 0.15  # the face is 0.65 m from the centre
        on_face = abs((0.5 + 0.15) * math.tan(angle)) <= 0.8  # the box is 1.6 m wide
        if on_face and to_face < fan.box_range_m:
            hits += 1
            assert r == pytest.approx(to_face, abs=1e-6)
        else:  # past the box's edge, or beyond the range: no return
            assert r == fan.box_range_m
    assert hits >= 5  # at least the front ±30°
    assert not reading.in_contact


def test_box_sensing_sees_nothing_when_turned_away_or_too_far() -> None:
    turned = pusher_behind_box(0.5, theta_rad=math.pi).box_sensing("pusher_l", H)
    rays = SensorSpec().box_rays
    assert turned.ranges_m == [1.0] * rays
    too_far = pusher_behind_box(1.2).box_sensing("pusher_l", H)
    assert too_far.ranges_m == [1.0] * rays


def test_an_obstacle_occludes_the_box() -> None:
    blocking = {"x_m": -0.7, "y_m": 0.0, "width_m": 0.1, "height_m": 2.0}
    reading = pusher_behind_box(0.5, obstacles=[blocking]).box_sensing("pusher_l", H)
    assert reading.ranges_m == [1.0] * SensorSpec().box_rays


def test_box_sensing_reports_contact_when_pushing() -> None:
    world = World(make_scenario(), seed=0)
    push(world)
    run(world, 1.0)
    reading = world.box_sensing("pusher_r", H)
    assert reading.in_contact
    straight_ahead = len(reading.ranges_m) // 2  # the fan's middle ray (an odd count)
    assert reading.ranges_m[straight_ahead] == pytest.approx(0.0, abs=0.003)


# ---------------------------------------------------------------------- target


@pytest.mark.parametrize("theta_rad", [0.0, math.pi / 2, -2.5])
def test_target_range_and_bearing_in_the_watcher_frame(theta_rad: float) -> None:
    world = World(make_scenario(robots={"watcher": {"x_m": 1.5, "theta_rad": theta_rad}}), seed=0)
    reading = world.target("watcher", H)
    assert reading.visible
    assert reading.range_m == pytest.approx(math.hypot(3.5, 15.0))
    expected = math.atan2(15.0, 3.5) - theta_rad
    assert math.cos(reading.bearing_rad - expected) == pytest.approx(1.0)
    assert -math.pi <= reading.bearing_rad < math.pi


def test_target_out_of_range_or_occluded_is_not_visible() -> None:
    assert (
        not World(make_scenario(sensors={"target_range_m": 10.0}), seed=0)
        .target("watcher", H)
        .visible
    )
    on_the_line = square(1.5 + 3.5 / 3, 5.0, 0.5)
    occluded = World(make_scenario(obstacles=[on_the_line]), seed=0).target("watcher", H)
    assert (occluded.visible, occluded.range_m, occluded.bearing_rad) == (False, 0.0, 0.0)


# ---------------------------------------------------------------------- determinism


def drive_script(world: World, ticks: int) -> str:
    """A fixed, varied command sequence; the SHA-256 of everything the world reported."""
    digest = hashlib.sha256()
    for i in range(ticks):
        phase = (i // 25) % 4
        for index, robot in enumerate(world.robot_names):
            left = PHI_MAX if phase != 1 else 0.3 * PHI_MAX * (index + 1) / 3
            right = PHI_MAX if phase != 2 else 0.5 * PHI_MAX
            world.set_wheels(robot, left, right)
        world.advance()
        readings = [world.truth(), world.lidar("watcher", H), world.target("watcher", H)]
        readings += [world.pose(r) for r in world.robot_names]
        readings += [world.box_sensing(p, H) for p in PUSHERS]
        digest.update(repr(readings).encode())
    return digest.hexdigest()


def test_same_scenario_seed_and_commands_give_identical_runs() -> None:
    scenario = load("noisy_static")
    first = drive_script(World(scenario, seed=7), 150)
    assert first == drive_script(World(scenario, seed=7), 150)
    assert first != drive_script(World(scenario, seed=8), 150)
    assert first != drive_script(World(scenario, seed=7), 149)


def test_runs_are_identical_across_processes() -> None:
    code = textwrap.dedent(
        """
        import sys
        sys.path.insert(0, sys.argv[1])
        from test_sim_world import drive_script
        from bus_schemas.scenario import load
        from sim.world import World
        print(drive_script(World(load("noisy_static"), seed=7), 60))
        """
    )
    here = Path(__file__).parent
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    result = subprocess.run(
        [sys.executable, "-c", code, str(here)],
        capture_output=True,
        text=True,
        check=True,
        env=env,
        cwd=here.parent.parent,
    )
    assert result.stdout.strip() == drive_script(World(load("noisy_static"), seed=7), 60)


def test_cheap_reaiming_matches_reaiming_everything(monkeypatch: pytest.MonkeyPatch) -> None:
    """_DiffDrive.pre_step skips writes it can prove irrelevant; that must change nothing."""
    scenario = load("paper_static")
    fast = drive_script(World(scenario, seed=1), 120)

    def reaim_everything(drive: Any) -> None:
        body, ctrl = drive.body, drive.ctrl
        ctrl.position, ctrl.angle = body.position, body.angle
        speed = drive.speed_mps
        ctrl.velocity = (speed * math.cos(body.angle), speed * math.sin(body.angle))
        ctrl.angular_velocity = drive.turn_rate_radps

    patched: Callable[[Any], None] = reaim_everything
    monkeypatch.setattr(world_module._DiffDrive, "pre_step", patched)
    assert drive_script(World(scenario, seed=1), 120) == fast


class PublicRays:
    """_RayCaster's reference: the same answers through pymunk's public segment query."""

    def __init__(self, space: Any) -> None:
        self.space = space

    def first(self, start: Any, end: Any, query: Any) -> tuple[object, float] | None:
        hit = self.space.segment_query_first(start, end, 0.0, query)
        return None if hit is None else (hit.shape._shape, hit.alpha)


@pytest.mark.parametrize("name", ["obstacles_row", "noisy_static"])
def test_direct_ray_casts_match_pymunks_segment_query(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The sensors cast through _RayCaster (chipmunk directly); pymunk's public query must give
    the very same readings (obstacles in the lidar, the box in contact, noise)."""
    fast = drive_script(World(load(name), seed=3), 120)
    monkeypatch.setattr(world_module, "_RayCaster", PublicRays)
    assert drive_script(World(load(name), seed=3), 120) == fast


# ---------------------------------------------------------------------- noise


def noisy(**noise: float) -> World:
    return lidar_world(noise=noise)


def test_without_noise_readings_are_exact() -> None:
    world = lidar_world()
    truth = world.truth().robots[0].pose
    assert world.pose("watcher") == truth


def test_noise_is_seeded() -> None:
    sigmas = {"range_sigma_m": 0.02, "bearing_sigma_rad": 0.01, "pose_sigma_m": 0.01}

    def readings(seed: int) -> list[object]:
        world = World(lidar_world(noise=sigmas).scenario, seed=seed)
        return [world.pose("watcher"), world.lidar("watcher", H), world.target("watcher", H)]

    assert readings(3) == readings(3)
    first, other = readings(3), readings(4)
    for a, b in zip(first, other, strict=True):
        assert a != b


def test_noise_has_the_configured_spread() -> None:
    world = noisy(pose_sigma_m=0.01, pose_sigma_rad=0.005, range_sigma_m=0.02)
    true_pose = world.truth().robots[0].pose
    poses = [world.pose("watcher") for _ in range(2000)]
    x_errors = [p.x_m - true_pose.x_m for p in poses]
    heading_errors = [p.theta_rad - true_pose.theta_rad for p in poses]
    assert _std(x_errors) == pytest.approx(0.01, rel=0.1)
    assert _std(heading_errors) == pytest.approx(0.005, rel=0.1)
    forward = [world.lidar("watcher", H).ranges_m[36] - 2.5 for _ in range(2000)]
    assert _std(forward) == pytest.approx(0.02, rel=0.1)
    assert abs(sum(forward) / len(forward)) < 0.002


def test_one_sensor_read_more_often_does_not_shift_another_sensors_noise() -> None:
    scenario = load("noisy_static")
    plain, busy = World(scenario, seed=5), World(scenario, seed=5)
    for _ in range(10):
        busy.lidar("watcher", H)
        busy.target("watcher", H)
    assert [plain.pose("watcher") for _ in range(5)] == [busy.pose("watcher") for _ in range(5)]


def _std(values: list[float]) -> float:
    mean = sum(values) / len(values)
    return math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))
