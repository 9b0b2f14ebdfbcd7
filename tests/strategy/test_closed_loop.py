"""Closed loop in physics (tests/harness/closed_loop.py): the pure strategy drives the pymunk
world with the distributed run's information discipline. Paper figures: mean deviation 0.0316 m
(static), 0.0211 m (moving target); the prototype of notes/strategy.md: 0.0036 / 0.0013 m."""

from __future__ import annotations

import dataclasses

import msgspec
import pytest

from bus_schemas.scenario import load
from pushwatch.faults.plan import load as load_plan
from sim.world import World
from tests.harness.closed_loop import MODERATE_NOISE, RunResult, run


def _ok(r: RunResult, mean_m: float, max_m: float) -> None:
    assert r.success, f"{r.scenario}: not delivered, {r.final_distance_m:.2f} m left"
    assert r.obstacle_collisions == 0
    assert r.wheel_limit_violations == 0 and r.strategy_eq5_violations == 0
    assert r.mean_deviation_m < mean_m, r.row()
    assert r.max_deviation_m < max_m, r.row()


def test_paper_static_reaches_the_truck_far_below_the_papers_deviation() -> None:
    """With the wider tracking turns (3.5 m) the start turn ends far enough right that the
    obstacle at (1.6, 5) is outside Eq. (10)'s corridor: the box passes it on the right (the
    side of Fig. 3) without an avoidance manoeuvre, its clearance above the η margin."""
    box_x_at_obstacle: list[float] = []

    def watch(world: World) -> None:
        box = world.truth().box
        if not box_x_at_obstacle and box.y_m >= 5.0:
            box_x_at_obstacle.append(box.x_m)

    r = run("paper_static", on_tick=watch)
    _ok(r, mean_m=0.003, max_m=0.01)  # paper: 0.0316 mean
    assert r.sim_time_s < 60.0
    assert box_x_at_obstacle and box_x_at_obstacle[0] > 1.6  # right of the obstacle (Fig. 3)
    assert r.min_box_clearance_m >= load("paper_static").strategy.eta_margin_m


def test_paper_static_with_one_turn_radius_goes_round_the_obstacle() -> None:
    """Tracking turns as tight as the avoidance turns (3 m, the prototype's): the formation
    heads straighter for the truck, Eq. (10) fires and it goes round to the right (Fig. 3)."""
    sc = load("paper_static")
    one = msgspec.structs.replace(sc.strategy, track_turn_radius_m=sc.strategy.turn_radius_m)
    r = run(sc, strategy=one)
    _ok(r, mean_m=0.003, max_m=0.01)
    assert r.modes["avoid_turn_r"] > 0 and r.modes["avoid_turn_l"] == 0


def test_paper_dynamic_reaches_the_moving_truck_far_below_the_papers_deviation() -> None:
    r = run("paper_dynamic")
    _ok(r, mean_m=0.003, max_m=0.01)  # paper: 0.0211 mean
    assert r.sim_time_s < 90.0
    assert r.modes["avoid_turn_r"] + r.modes["avoid_turn_l"] > 0


@pytest.mark.parametrize(
    ("name", "turn"),
    [
        ("obstacle_left", "avoid_turn_r"),
        ("obstacle_right", "avoid_turn_l"),
        ("obstacles_row", None),
        ("wall", "avoid_turn_r"),
        ("target_behind", None),
    ],
)
def test_shipped_scenarios(name: str, turn: str | None) -> None:
    r = run(name)
    # target_behind's U-turn (≈ 200°, radius ≈ 4 m) sweeps ground beyond the 5 m the lidar
    # covered from the start; the shipped worlds run without holds for it (scan_holds off),
    # and with them the watcher scouts it on a route round the formation (scout_route.py).
    _ok(r, mean_m=0.006, max_m=0.015)
    if turn is not None:
        assert r.modes[turn] > 0  # the side Eq. (11) had to choose
        other = "avoid_turn_l" if turn == "avoid_turn_r" else "avoid_turn_r"
        assert r.modes[other] == 0


def test_obstacles_row_avoids_each_obstacle_once() -> None:
    """Every avoidance runs approach → turn → pass once and is not re-triggered by the obstacle
    it passed. (After the first detour right the formation is at y ≈ −1 when the second
    obstacle, y ∈ [−1.25, −0.45], comes up: Eq. (11) rightly goes right again, the shorter way,
    and the third obstacle is then no longer in the way: two avoidances, not three.)"""
    r = run("obstacles_row", keep_trace=True)
    _ok(r, mean_m=0.006, max_m=0.015)
    entries = [b for (_, a, _), (_, b, _) in zip(r.trace, r.trace[1:], strict=False) if a != b]
    avoid = [m for m in entries if m.startswith("avoid")]
    assert avoid.count("avoid_pass") in (2, 3)
    # Each avoidance: [approach (none when plan_turn found a corridor at once)], turn, pass.
    groups = "".join(
        "a" if m == "avoid_approach" else "p" if m == "avoid_pass" else "t" for m in avoid
    )
    assert groups.replace("atp", "").replace("tp", "") == "", avoid


@pytest.mark.parametrize("name", ["noisy_static", "paper_dynamic"])
def test_moderate_sensor_noise(name: str) -> None:
    r = run(name, seed=1, noise=MODERATE_NOISE)
    _ok(r, mean_m=0.0316 / 3, max_m=0.03)


def test_the_printed_eq13_loses_the_formation_where_the_common_centre_turn_keeps_it() -> None:
    """Ambiguity: Eq. (13) as printed, open loop as in the paper, in the same world."""
    sc = load("paper_static")
    printed = msgspec.structs.replace(sc.strategy, turn_model="paper_eq13", formation_gain=0.0)
    r = run(sc, strategy=printed, max_time_s=90.0)
    common = run(sc, strategy=msgspec.structs.replace(sc.strategy, formation_gain=0.0))
    assert common.success and common.mean_deviation_m < 0.006
    assert r.mean_deviation_m > 10 * common.mean_deviation_m


def test_closed_loop_is_deterministic() -> None:
    a, b = (
        run("paper_dynamic", seed=3, noise=MODERATE_NOISE),
        run("paper_dynamic", seed=3, noise=MODERATE_NOISE),
    )
    assert dataclasses.replace(a, wall_time_s=0.0) == dataclasses.replace(b, wall_time_s=0.0)


@pytest.mark.parametrize(
    ("name", "goal_m"), [("paper_static_pushed", 0.005), ("paper_dynamic_disturbed", 0.003)]
)
def test_a_box_slid_along_the_pushers_is_recentred(name: str, goal_m: float) -> None:
    """Issue 12's goals (mean deviation ≤ 5 mm static, ≤ 3 mm moving) with pushes, a drawn
    box and wheel slip, seeds 0-4: the pushers see the box slid along their front (the wide
    fan) and turn it back into the middle (``recentre``, on by default). Without it the
    same runs miss the goals: pushes and turns leave the box 9-15 cm off centre."""
    sc = load(name)
    for seed in range(5):
        r = run(sc, seed)
        _ok(r, mean_m=goal_m, max_m=0.08)  # the max is the pushes themselves
        assert r.min_box_clearance_m >= sc.strategy.eta_margin_m - 0.02
    assert sc.strategy.recentre
    off = msgspec.structs.replace(sc.strategy, recentre=False)
    assert max(run(sc, seed, strategy=off).mean_deviation_m for seed in range(5)) > goal_m


@pytest.mark.parametrize("noise", [None, MODERATE_NOISE], ids=["exact", "noisy"])
def test_three_pushers_deliver_the_wide_box_below_the_papers_deviation(
    noise: msgspec.Struct | None,
) -> None:
    """paper_static_3pushers (issue 14.5): three pushers behind a 2.4 m, 15 kg box, the
    virtual robot their centroid; every pusher's wheels within Eq. (5), the three decide from
    the same perception every tick and their confirmed formations are one (the harness checks
    that each tick)."""
    for seed in (0, 1):
        r = run("paper_static_3pushers", seed, noise=noise)  # type: ignore[arg-type]
        _ok(r, mean_m=0.0316, max_m=0.05)  # paper: 0.0316 mean (measured: 3.5-6.8 mm)
        assert r.perception_apart_ticks == 0
        assert r.modes["avoid_turn_r"] > 0  # it went round the obstacle, as the pair does not
        assert r.sim_time_s < 60.0


@pytest.mark.parametrize("at_s", [16.0, 20.0, 24.0, 28.0])
def test_a_box_spun_by_a_corner_push_is_squared_again_and_delivered(at_s: float) -> None:
    """Re-centring on and the shipped ``box_shoved`` plan, its corner push (20 N for 1 s at
    the front-right corner: ~50° of spin in 1.5 s) moved to 16-28 s: the pair turns with the
    spun box until its face is square (pusher.resquare_turn) and delivers it. Before, each of
    these runs lost the box (the pusher left behind its far end stopped; time limit)."""
    sc = load("paper_static")
    wide = msgspec.structs.replace(sc.sensors, box_rays=41, box_fov_rad=2.5)
    sc = msgspec.structs.replace(
        sc, strategy=msgspec.structs.replace(sc.strategy, recentre=True), sensors=wide
    )
    plan = load_plan("box_shoved")
    moved = tuple(
        msgspec.structs.replace(rule, push=msgspec.structs.replace(rule.push, at_s=at_s))
        if rule.name == "lean_right" and rule.push is not None
        else rule
        for rule in plan.rules
    )
    r = run(sc, pushes=msgspec.structs.replace(plan, rules=moved))
    _ok(r, mean_m=0.05, max_m=0.6)  # the spin itself: the box ~0.5 m off for a moment
    assert r.sim_time_s < 65.0
    assert r.min_box_clearance_m >= sc.strategy.eta_margin_m - 0.02
