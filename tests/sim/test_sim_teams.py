"""Several teams in one world (issue 14, item 6): one pymunk space with each team's box,
truck and robots; another team's bodies are bodies and obstacles for everyone's sensors, a
contact between two teams is a collision of both, and truth, goal and counts are per team."""

from __future__ import annotations

import math

from bus_schemas import messages as m
from bus_schemas.scenario import Scenario, load, loads
from sim.world import World
from tests.bus.teams_world import TWO_TEAMS

H = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
TEXT = TWO_TEAMS.read_text(encoding="utf-8")


def lanes_apart(dx_m: float, *, b_pusher_l_theta: float = 0.0) -> Scenario:
    """The two-team world with team b's lane ``dx_m`` from team a's (12 m as shipped)."""
    shift = dx_m - 12.0
    text = TEXT
    for x in (12.0, 17.0, 13.5, 11.45, 13.6):
        text = text.replace(f"x_m = {x}", f"x_m = {x + shift:g}")
    text = text.replace(
        'id = "b_pusher_l"\n', f'id = "b_pusher_l"\ntheta_rad = {b_pusher_l_theta}\n'
    )
    return loads(text, "lanes_apart")


def only_team_a(scenario: Scenario) -> Scenario:
    return scenario.team_worlds()[0].scenario


def test_each_team_has_its_own_box_truck_robots_and_goal() -> None:
    world = World(load(str(TWO_TEAMS)), seed=0)
    assert world.team_names == ("a", "b")
    a, b = world.truth("a"), world.truth("b")
    assert [r.name for r in a.robots] == ["a_watcher", "a_pusher_l", "a_pusher_r"]
    assert [r.name for r in b.robots] == ["b_watcher", "b_pusher_l", "b_pusher_r"]
    assert (a.box.x_m, b.box.x_m, a.truck.x_m, b.truck.x_m) == (0.0, 12.0, 5.0, 17.0)
    assert world.distance_to_goal_m("b") == math.hypot(5.0, 15.0)
    assert not world.goal_reached("a") and not world.goal_reached("b")
    # every robot of the world has a body and sensors, by its (world-unique) id
    assert world.robot_names == tuple(r.id for r in load(str(TWO_TEAMS)).world_team())


def test_far_lanes_see_nothing_of_each_other() -> None:
    """As shipped (12 m apart): each team's readings are those of its world alone."""
    both, alone = World(load(str(TWO_TEAMS)), seed=0), World(only_team_a(load(str(TWO_TEAMS))), 0)
    for robot in ("a_watcher", "a_pusher_l"):
        assert both.lidar(robot, H) == alone.lidar(robot, H)
        assert both.box_sensing(robot, H) == alone.box_sensing(robot, H)
        assert both.target(robot, H) == alone.target(robot, H)


def test_another_teams_box_and_robots_are_obstacles_to_the_lidar() -> None:
    near = lanes_apart(3.0)  # b's box at x = 3, its pushers at x = 2.45: 1-1.5 m from a_watcher
    both, alone = World(near, seed=0), World(only_team_a(near), seed=0)
    seen, unseen = both.lidar("a_watcher", H).ranges_m, alone.lidar("a_watcher", H).ranges_m
    shorter = [k for k, (x, y) in enumerate(zip(seen, unseen, strict=True)) if x < y]
    assert shorter, "team b's box and pushers ahead of a_watcher were not seen"
    assert all(x <= y for x, y in zip(seen, unseen, strict=True))
    # the rays that hit lie towards +x (b's lane), where b's box and pushers stand
    scan = both.lidar("a_watcher", H)
    bearings = [scan.angle_min_rad + k * scan.angle_increment_rad for k in shorter]
    assert all(math.cos(b) > 0 for b in bearings)
    # straight ahead (bearing 0) the face of b's box at x = 2.6, 1.1 m from a_watcher at 1.5
    ahead = round(-scan.angle_min_rad / scan.angle_increment_rad)
    assert abs(seen[ahead] - 1.1) < 1e-9
    # nothing nearer than b_pusher_l's surface
    assert min(seen) >= math.hypot(2.45 - 1.5, 0.6) - 0.15 - 1e-9


def test_a_contact_between_two_teams_is_a_collision_of_both() -> None:
    # b_pusher_l turned to face team a's box, 2 m away, and driven at it
    world = World(lanes_apart(3.0, b_pusher_l_theta=math.pi), seed=0)
    for _ in range(80):
        world.set_wheels("b_pusher_l", 8.0, 8.0)
        world.advance()
    assert world.team_collisions("a") >= 1 and world.team_collisions("b") >= 1
    assert world.obstacle_collisions == 0  # no static obstacle was touched
    # the world counts each contact between the teams once; each team has it in its own count
    assert 1 <= world.collisions <= min(world.team_collisions("a"), world.team_collisions("b"))
    assert world.truth("a").box.x_m < 0.0  # team a's box was pushed back: a body, not a ghost
    pusher = next(r for r in world.truth("b").robots if r.name == "b_pusher_l")
    assert not pusher.box_contact  # touching another team's box is not touching its own
    assert world.team_wheel_limit_violations("b") == 0


def test_a_one_team_world_is_one_team() -> None:
    world = World(load("paper_static"), seed=0)
    assert world.team_names == ("",)
    assert world.truth() == world.truth("")
    assert world.team_collisions() == world.collisions == world.obstacle_collisions
