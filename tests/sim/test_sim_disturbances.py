"""The world's disturbances: floor regions, drawn box parameters, pushes and wheel noise.

Each test changes one thing against the plain world, so what it measures is that thing's doing.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from bus_schemas.scenario import FloorRegion, Push
from sim.disturbances import FloorMap, draw_box, start_tick, support_weights
from sim.world import World
from tests.sim.test_sim_world import PHI_MAX, H, drive_script, make_scenario

G = 9.81
BOX_MASS = 10.0
# A floor patch under the whole box at the start (the box spans x ∈ [-0.4, 0.4], y ∈ ±0.8).
UNDER_THE_BOX = {"x_m": 0.5, "y_m": 0.0, "width_m": 3.0, "height_m": 2.0}


def box_x(world: World) -> float:
    return world.truth().box.x_m


def run(world: World, ticks: int) -> World:
    for _ in range(ticks):
        world.advance()
    return world


def forward_shove(impulse_ns: float, **fields: Any) -> dict[str, Any]:
    """A push at t = 0 along +x, away from the pushers resting on the rear edge."""
    return {"push": [{"at_s": 0.0, "impulse_ns": impulse_ns, **fields}]}


def box_velocity(world: World) -> tuple[float, float, float]:
    """(vx, vy, ω) of the box's centre of gravity, from the body (a test may look inside)."""
    body = world._box_body
    return float(body.velocity.x), float(body.velocity.y), float(body.angular_velocity)


# ---------------------------------------------------------------------- floor regions


def test_the_box_slides_less_on_a_high_friction_patch_as_coulomb_says() -> None:
    """Shoved to 0.5 m/s, the box slides v²/(2μg): 8.5 cm at μ 0.15, a quarter of it at 0.6.

    The stepped physics slides a few millimetres further (measured: +5 % at μ 0.15, +9 % at
    0.6, about a physics step at the start speed and a step at the end), never less."""
    shove = {"disturbances": forward_shove(5.0)}
    plain = run(World(make_scenario(**shove), seed=0), 20)
    rough_floor = [{**UNDER_THE_BOX, "ground_mu": 0.6}]
    rough = run(World(make_scenario(floor=rough_floor, **shove), seed=0), 20)
    v = 5.0 / BOX_MASS
    for world, mu in ((plain, 0.15), (rough, 0.6)):
        theory = v**2 / (2 * mu * G)
        assert theory <= box_x(world) <= 1.12 * theory
    assert box_x(rough) < 0.3 * box_x(plain)
    assert rough.disturbance().box_ground_mu == pytest.approx(0.6)
    assert plain.disturbance().box_ground_mu == pytest.approx(0.15)


def test_a_patch_the_box_never_reaches_changes_nothing() -> None:
    far = [{"x_m": 20.0, "y_m": 20.0, "radius_m": 1.0, "ground_mu": 1.5, "traction_mu": 0.01}]
    assert drive_script(World(make_scenario(floor=far), seed=0), 60) == drive_script(
        World(make_scenario(), seed=0), 60
    )


def test_friction_changes_where_the_box_crosses_onto_a_strip() -> None:
    """Shoved along +x onto a strip that begins 10 cm ahead of its front support
    points (x = 0.2 m): those on the strip drag harder, so it stops sooner than on the plain
    floor."""
    strip = [{"x_m": 1.3, "y_m": 0.0, "width_m": 2.0, "height_m": 4.0, "ground_mu": 1.0}]
    shove = {"disturbances": forward_shove(8.0)}
    plain = run(World(make_scenario(**shove), seed=0), 30)
    onto = run(World(make_scenario(floor=strip, **shove), seed=0), 30)
    assert 0.0 < box_x(onto) < box_x(plain)
    state = onto.disturbance()
    assert 0.15 < state.box_ground_mu <= 1.0  # front points on the strip, rear ones not (yet)


def test_a_low_traction_patch_lets_the_wheels_spin() -> None:
    """From rest, a robot gains at most μ·g·t: 0.05 × 9.81 × 0.1 s ≈ 5 cm/s on ice, 0.4 on
    the plain floor (its top speed)."""
    ice = [{"x_m": 1.5, "y_m": 0.0, "radius_m": 0.6, "traction_mu": 0.05}]  # under the watcher
    moved = {}
    for name, floor in (("plain", []), ("ice", ice)):
        world = World(make_scenario(floor=floor), seed=0)
        world.set_wheels("watcher", PHI_MAX, PHI_MAX)
        run(world, 1)
        moved[name] = world.truth().robots[0].pose.x_m - 1.5
        assert world.disturbance().traction_mu["watcher"] == (0.05 if floor else 0.6)
    assert moved["ice"] < 0.05 * G * 0.1 * 0.1  # ½·a·t² at most
    assert moved["plain"] > 5 * moved["ice"]


def test_the_later_region_lies_on_top_and_shapes_contain_what_they_should() -> None:
    floor = FloorMap(
        [
            FloorRegion(x_m=0.0, y_m=0.0, width_m=4.0, height_m=1.0, ground_mu=0.3),
            FloorRegion(x_m=1.0, y_m=0.0, radius_m=0.3, ground_mu=0.9),
            FloorRegion(vertices=[(3.0, 3.0), (4.0, 3.0), (3.5, 4.0)], traction_mu=0.1),
        ]
    )
    assert floor.region_at(1.0, 0.0, ground=True) == 1  # the disc on the strip
    assert floor.region_at(-1.0, 0.4, ground=True) == 0
    assert floor.region_at(-1.0, 0.6, ground=True) == -1
    assert floor.region_at(3.5, 3.5, ground=False) == 2
    assert floor.region_at(3.5, 3.5, ground=True) == -1  # it sets traction only
    assert floor.region_at(3.1, 3.9, ground=False) == -1  # outside the triangle's slanted edge
    assert floor.ground_mu(-1, 0.15) == 0.15 and floor.traction_mu(2, 0.6) == 0.1


# ---------------------------------------------------------------------- pushes


def test_an_impulse_changes_the_box_velocity_by_impulse_over_mass() -> None:
    frictionless = {"box": {"ground_mu": 0.0, "mass_kg": 12.5}}
    world = World(make_scenario(**frictionless, disturbances=forward_shove(5.0)), seed=0)
    run(world, 1)
    vx, vy, omega = box_velocity(world)
    assert vx == pytest.approx(5.0 / 12.5, rel=1e-9)
    assert abs(vy) < 1e-12 and abs(omega) < 1e-12


def test_a_force_over_a_duration_gives_force_times_duration() -> None:
    frictionless = {"box": {"ground_mu": 0.0}}
    force = {"push": [{"at_s": 0.0, "force_n": 20.0, "duration_s": 0.25, "direction_rad": 0.0}]}
    world = World(make_scenario(**frictionless, disturbances=force), seed=0)
    (applied,) = world.disturbance().pushes
    assert (applied.impulse_x_ns, applied.duration_s) == pytest.approx((5.0, 0.25))
    run(world, 2)  # 0.2 s: 48 of the 60 physics steps
    assert box_velocity(world)[0] == pytest.approx(20.0 * 0.2 / BOX_MASS, rel=1e-9)
    run(world, 2)
    assert box_velocity(world)[0] == pytest.approx(20.0 * 0.25 / BOX_MASS, rel=1e-9)


def test_a_push_begins_at_the_first_tick_at_or_after_its_time() -> None:
    assert [start_tick(t, 100_000_000) for t in (0.0, 0.05, 0.1, 0.1000001, 2.3)] == [
        0, 1, 1, 2, 23,
    ]  # fmt: skip
    world = World(make_scenario(disturbances=forward_shove(5.0, at_s=0.25)), seed=0)
    seen = []
    for _ in range(5):
        seen.append(len(world.disturbance().pushes))
        world.advance()
    assert seen == [0, 0, 0, 1, 0]
    assert box_x(world) > 0.0


def test_a_push_in_the_box_frame_turns_with_the_box() -> None:
    """A box rotated by 90°: "along the box's heading" is +y in the world."""
    turned = {
        "box": {"theta_rad": math.pi / 2},
        "robots": {
            "watcher": {"x_m": 0.0, "y_m": 1.5},
            "pusher_l": {"x_m": -0.6, "y_m": -0.55},
            "pusher_r": {"x_m": 0.6, "y_m": -0.55},
        },
    }
    shove = forward_shove(5.0, frame="box", x_m=0.4)  # at the front edge's middle
    (applied,) = World(make_scenario(**turned, disturbances=shove), seed=0).disturbance().pushes
    assert applied.impulse_x_ns == pytest.approx(0.0, abs=1e-12)
    assert applied.impulse_y_ns == pytest.approx(5.0)
    assert (applied.x_m, applied.y_m) == pytest.approx((0.0, 0.4))


def test_the_fault_plans_pushes_come_after_the_scenarios_and_name_their_rule() -> None:
    extra = [("shove", Push(at_s=0.0, impulse_ns=2.0, direction_rad=math.pi / 2))]
    world = World(make_scenario(disturbances=forward_shove(5.0)), seed=0, extra_pushes=extra)
    assert [(p.source, round(p.impulse_y_ns, 9)) for p in world.disturbance().pushes] == [
        ("scenario", 0.0),
        ("shove", 2.0),
    ]


# ---------------------------------------------------------------------- the box's draws


def test_a_box_with_its_centre_of_mass_off_centre_starts_and_rests_where_it_was_put() -> None:
    """pymunk keeps the centre of gravity's world point: set in the wrong order, the box's
    origin jumped by the (turned) offset at the first step."""
    turned = {
        "box": {"theta_rad": math.pi / 2, "x_m": 0.3, "y_m": -0.2},
        "robots": {
            "watcher": {"x_m": 0.3, "y_m": 1.5},
            "pusher_l": {"x_m": -0.3, "y_m": -0.75},
            "pusher_r": {"x_m": 0.9, "y_m": -0.75},
        },
        "disturbances": {"box": {"com_x_m": [0.15, 0.15], "com_y_m": [-0.3, -0.3]}},
    }
    world = run(World(make_scenario(**turned), seed=0), 3)
    box = world.truth().box
    assert (box.x_m, box.y_m, box.theta_rad) == pytest.approx((0.3, -0.2, math.pi / 2), abs=1e-12)


def test_a_centre_of_mass_offset_makes_a_centred_push_turn_the_box() -> None:
    """The impulse J along +x at the geometric centre, the centre of mass cy to the left:
    the lever arm is −cy across, so ω = cy·J / I (counter-clockwise for cy > 0)."""
    draws = {"com_y_m": [0.2, 0.2]}
    frictionless = {"box": {"ground_mu": 0.0}}
    world = World(
        make_scenario(**frictionless, disturbances={"box": draws, **forward_shove(5.0)}), seed=0
    )
    centred = World(make_scenario(**frictionless, disturbances=forward_shove(5.0)), seed=0)
    run(world, 1)
    run(centred, 1)
    inertia = BOX_MASS * (0.8**2 + 1.6**2) / 12.0
    assert box_velocity(world)[2] == pytest.approx(0.2 * 5.0 / inertia, rel=1e-9)
    assert box_velocity(centred)[2] == pytest.approx(0.0, abs=1e-12)


def test_the_heavier_side_drags_more_so_a_steady_centred_push_yaws_the_box() -> None:
    """With friction, the centre of mass to the left (+y) puts more weight on the left support
    points, so the floor's drag acts through the centre of mass while the force acts at the
    geometric centre: the left lags and the box yaws to the left (positive). Centred, it
    goes straight."""
    push = {"push": [{"at_s": 0.0, "force_n": 25.0, "duration_s": 2.0}]}
    left_heavy = {"box": {"com_y_m": [0.3, 0.3]}, **push}
    yaw = run(World(make_scenario(disturbances=left_heavy), seed=0), 20).truth().box.theta_rad
    level = run(World(make_scenario(disturbances=push), seed=0), 20).truth().box.theta_rad
    assert abs(level) < 1e-9
    assert yaw > 0.01


def test_support_weights_put_the_resultant_through_the_centre_of_mass() -> None:
    points = [(x, y) for x in (-0.2, 0.2) for y in (-0.6, -0.2, 0.2, 0.6)]
    weights = support_weights(points, 0.05, -0.1)
    assert sum(weights) == pytest.approx(1.0)
    assert sum(w * x for w, (x, _) in zip(weights, points, strict=True)) == pytest.approx(0.05)
    assert sum(w * y for w, (_, y) in zip(weights, points, strict=True)) == pytest.approx(-0.1)
    assert support_weights(points, 0.0, 0.0) == [0.125] * 8


def test_box_draws_are_seeded_independent_and_inside_their_ranges() -> None:
    ranges = {"mass_kg": [8.0, 14.0], "ground_mu": [0.1, 0.3], "com_x_m": [-0.1, 0.1]}
    sc = make_scenario(disturbances={"box": ranges})
    draws = [draw_box(sc.box, sc, seed) for seed in range(20)]
    assert draws[3] == draw_box(sc.box, sc, 3)  # same seed, same draw
    assert len(set(draws)) == 20
    assert all(8.0 <= d.mass_kg <= 14.0 and 0.1 <= d.ground_mu <= 0.3 for d in draws)
    assert all(-0.1 <= d.com_x_m <= 0.1 and d.com_y_m == 0.0 for d in draws)
    # Giving one more range does not move another's draw.
    fewer = make_scenario(disturbances={"box": {"ground_mu": [0.1, 0.3]}})
    assert draw_box(fewer.box, fewer, 5).ground_mu == draws[5].ground_mu
    assert draw_box(fewer.box, fewer, 5).mass_kg == BOX_MASS
    world = World(sc, seed=3)
    assert world.disturbance().box_mass_kg == draws[3].mass_kg
    assert world._box_body.mass == draws[3].mass_kg


# ---------------------------------------------------------------------- wheel noise


def test_wheel_scales_set_the_speed_and_turn_rate_over_the_ground() -> None:
    """Both wheels told φ: the robot runs at r·φ·(s_l + s_r)/2 and turns at r·φ·(s_r − s_l)/d,
    with the drawn scales; the command is within limits, so no violation is counted."""
    sc = make_scenario(disturbances={"wheels": {"scale_sigma": 0.1}})
    world = World(sc, seed=4)
    s_l, s_r = world.disturbance().wheel_scales["watcher"]
    assert abs(s_l - 1.0) > 0.01 and abs(s_r - 1.0) > 0.01 and s_l != s_r
    phi = 0.5 * PHI_MAX
    world.set_wheels("watcher", phi, phi)
    run(world, 10)  # past the traction-limited start
    before = world.truth().robots[0].pose
    run(world, 10)
    after = world.truth().robots[0].pose
    r, d = 0.05, 0.30
    assert after.theta_rad - before.theta_rad == pytest.approx(r * phi * (s_r - s_l) / d, rel=0.01)
    chord = math.hypot(after.x_m - before.x_m, after.y_m - before.y_m)
    assert chord == pytest.approx(r * phi * (s_l + s_r) / 2.0, rel=0.01)
    assert world.wheel_limit_violations == 0


def test_wheel_noise_is_per_robot_seeded_and_drawn_every_tick() -> None:
    sc = make_scenario(disturbances={"wheels": {"noise_sigma": 0.1}})
    plain = drive_script(World(make_scenario(), seed=4), 40)
    noisy = drive_script(World(sc, seed=4), 40)
    assert noisy != plain
    assert noisy == drive_script(World(sc, seed=4), 40)
    assert noisy != drive_script(World(sc, seed=5), 40)


# ---------------------------------------------------------------------- all at once


EVERYTHING: dict[str, Any] = {
    "floor": [
        {"x_m": 0.0, "y_m": 3.0, "width_m": 8.0, "height_m": 0.6, "ground_mu": 0.35},
        {"x_m": 1.0, "y_m": 1.5, "radius_m": 0.7, "ground_mu": 0.05, "traction_mu": 0.3},
    ],
    "disturbances": {
        "box": {"mass_kg": [8.0, 14.0], "ground_mu": [0.12, 0.2], "com_y_m": [-0.15, 0.15]},
        "push": [
            {"at_s": 2.0, "impulse_ns": 6.0, "direction_rad": 0.0},
            {"at_s": 4.0, "force_n": 15.0, "duration_s": 0.5, "frame": "box", "y_m": 0.5},
        ],
        "wheels": {"scale_sigma": 0.02, "noise_sigma": 0.05},
    },
}


def test_a_disturbed_world_repeats_bit_for_bit_from_its_seed() -> None:
    sc = make_scenario(**EVERYTHING)
    first = drive_script(World(sc, seed=11), 100)
    assert first == drive_script(World(sc, seed=11), 100)
    assert first != drive_script(World(sc, seed=12), 100)
    assert first != drive_script(World(make_scenario(), seed=11), 100)


def test_the_floors_broad_phase_matches_testing_every_region_every_step(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """_near_floor skips the regions a body cannot reach within a tick; that must change
    nothing (the regions here lie on the route, a shove throws the box across them)."""
    sc = make_scenario(**EVERYTHING)
    fast = drive_script(World(sc, seed=3), 100)
    everywhere = FloorMap.near

    def near_all(self: FloorMap, x_m: float, y_m: float, _radius_m: float, *, ground: bool) -> Any:
        return everywhere(self, x_m, y_m, 1.0e9, ground=ground)

    monkeypatch.setattr(FloorMap, "near", near_all)
    assert drive_script(World(sc, seed=3), 100) == fast


def test_readings_are_unchanged_by_asking_for_the_disturbance() -> None:
    """disturbance() only reads: asking for it every tick changes no reading."""
    sc = make_scenario(**EVERYTHING)
    asked = World(sc, seed=2)
    for _ in range(60):
        asked.disturbance()
        asked.set_wheels("pusher_l", PHI_MAX, PHI_MAX)
        asked.advance()
    quiet = World(sc, seed=2)
    for _ in range(60):
        quiet.set_wheels("pusher_l", PHI_MAX, PHI_MAX)
        quiet.advance()
    assert asked.truth() == quiet.truth()
    assert asked.box_sensing("pusher_l", H) == quiet.box_sensing("pusher_l", H)
