"""Shipped scenarios load, are geometrically what their comments claim; bad files are refused."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import pytest

from bus_schemas.geometry import box_corners
from bus_schemas.scenario import Scenario, ScenarioError, builtin_names, load
from sim.metrics import point_polygon_distance, polygon_distance
from sim.world import World

SHIPPED = builtin_names()
REQUIRED = {
    "paper_static",
    "paper_dynamic",
    "obstacle_left",
    "obstacle_right",
    "obstacles_row",
    "wall",
    "target_behind",
    "noisy_static",
}
# Scenarios whose straight route from the box to the truck must be blocked for the box but not
# for the watcher (so they test the formation's avoidance, not the watcher's).
DETOURS = ("obstacle_left", "obstacle_right", "obstacles_row", "wall")
WATCHER_MARGIN_M = 0.25


def scenario_file(name: str) -> Path:
    return Path(str(resources.files("bus_schemas") / "scenarios" / f"{name}.toml"))


def polygons(scenario: Scenario) -> list[list[tuple[float, float]]]:
    return [spec.polygon() for spec in scenario.obstacles]


def test_the_required_scenarios_are_shipped() -> None:
    assert set(SHIPPED) >= REQUIRED


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_loads_and_says_what_it_tests(name: str) -> None:
    scenario = load(name)
    assert scenario.name == name
    assert scenario.description
    assert scenario_file(name).read_text(encoding="utf-8").startswith("#")


# Every team of every shipped scenario, as the world its processes see (one for most).
TEAMS = [(name, team.name) for name in SHIPPED for team in load(name).team_worlds()]


def team_world(name: str, team: str) -> Scenario:
    return next(w.scenario for w in load(name).team_worlds() if w.name == team)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_builds_a_world_that_steps(name: str) -> None:
    scenario = load(name)
    world = World(scenario, seed=0)
    world.advance()
    assert world.obstacle_collisions == 0
    for team in scenario.team_worlds():
        assert world.truth(team.name).box.x_m == team.scenario.box.x_m


@pytest.mark.parametrize(("name", "team_name"), TEAMS)
def test_start_is_clear_and_pushers_touch_the_rear_edge(name: str, team_name: str) -> None:
    scenario = team_world(name, team_name)
    box = scenario.box
    corners = box_corners(box.x_m, box.y_m, box.theta_rad, box.width_m, box.depth_m)
    radius = scenario.robot.radius_m
    team = scenario.team  # every robot (k pushers: issue 14.5)
    for polygon in polygons(scenario):
        assert polygon_distance(corners, polygon) > 0.5
        for start in team:
            assert point_polygon_distance((start.x_m, start.y_m), polygon) > radius + 0.5
    rear_edge_x = box.x_m - box.depth_m / 2.0
    pushers = [robot for robot in team if robot.role.startswith("pusher_")]
    assert len(pushers) == scenario.roles.pushers
    for pusher in pushers:
        assert pusher.x_m + radius == pytest.approx(rear_edge_x)
        assert abs(pusher.y_m - box.y_m) < box.width_m / 2.0


@pytest.mark.parametrize(("name", "team"), TEAMS)
def test_the_goal_area_is_free_of_obstacles(name: str, team: str) -> None:
    """Constraint 4 (a feasible path): the box can sit at the truck wherever the truck goes."""
    scenario = team_world(name, team)
    truck = scenario.truck
    reach = scenario.sim.goal_distance_m + math.hypot(scenario.box.width_m, scenario.box.depth_m)
    for t in range(0, math.ceil(scenario.sim.max_time_s) + 1, 5):
        where = (truck.x_m + truck.vx_mps * t, truck.y_m + truck.vy_mps * t)
        for polygon in polygons(scenario):
            assert point_polygon_distance(where, polygon) > reach


def _gap_to_route(
    start: tuple[float, float], end: tuple[float, float], polygon: list[tuple[float, float]]
) -> float:
    """Gap between the segment start→end and a polygon: the route's clearance half-width."""
    samples = 400
    return min(
        point_polygon_distance(
            (
                start[0] + (end[0] - start[0]) * i / samples,
                start[1] + (end[1] - start[1]) * i / samples,
            ),
            polygon,
        )
        for i in range(samples + 1)
    )


@pytest.mark.parametrize("name", DETOURS)
def test_detour_scenarios_block_the_box_but_not_the_watcher(name: str) -> None:
    scenario = load(name)
    box, truck, watcher = scenario.box, scenario.truck, scenario.robots.watcher
    half_width = box.width_m / 2.0
    route = ((box.x_m, box.y_m), (truck.x_m, truck.y_m))
    gaps = [_gap_to_route(*route, polygon) for polygon in polygons(scenario)]
    assert all(gap < half_width for gap in gaps), "every obstacle must be in the box's way"
    watcher_route = ((watcher.x_m, watcher.y_m), (truck.x_m, truck.y_m))
    for polygon in polygons(scenario):
        clearance = _gap_to_route(*watcher_route, polygon) - scenario.robot.radius_m
        assert clearance >= WATCHER_MARGIN_M


@pytest.mark.parametrize(("name", "side"), [("obstacle_left", 1.0), ("obstacle_right", -1.0)])
def test_side_scenarios_put_the_obstacle_on_their_side(name: str, side: float) -> None:
    (obstacle,) = load(name).obstacles
    assert obstacle.y_m * side > 0.0


def test_target_behind_needs_more_than_a_quarter_turn() -> None:
    scenario = load("target_behind")
    bearing = math.atan2(scenario.truck.y_m, scenario.truck.x_m) - scenario.box.theta_rad
    assert abs(math.remainder(bearing, 2 * math.pi)) > math.radians(90)


def test_paper_dynamic_truck_is_slower_than_the_formation() -> None:
    scenario = load("paper_dynamic")
    formation_speed = scenario.robot.wheel_radius_m * scenario.robot.phi_max_radps
    truck_speed = math.hypot(scenario.truck.vx_mps, scenario.truck.vy_mps)
    assert 0.0 < truck_speed < formation_speed


def test_noisy_static_is_paper_static_plus_noise() -> None:
    noisy, plain = load("noisy_static"), load("paper_static")
    assert noisy.obstacles == plain.obstacles
    assert noisy.truck == plain.truck
    assert noisy.robots == plain.robots
    assert noisy.noise.range_sigma_m == pytest.approx(0.02)
    assert noisy.noise.bearing_sigma_rad == pytest.approx(math.radians(0.5), rel=1e-3)
    assert noisy.noise.pose_sigma_m == pytest.approx(0.01)
    assert noisy.noise.pose_sigma_rad == pytest.approx(math.radians(0.3), rel=1e-3)


# ---------------------------------------------------------------------- bad files

VALID = """
name = "bad"
[truck]
x_m = 5.0
y_m = 15.0
[robots.watcher]
x_m = 1.5
y_m = 0.0
[robots.pusher_l]
x_m = -0.55
y_m = 0.6
[robots.pusher_r]
x_m = -0.55
y_m = -0.6
"""


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (VALID.replace("x_m = 5.0", 'x_m = "five"'), "$.truck.x_m"),
        (VALID + "\n[sim]\nphysics_hz = 240.5\n", "$.sim.physics_hz"),
        (VALID.replace("y_m = 15.0", "y_m = 15.0\ncolour = 'red'"), "colour"),
        (VALID + "\n[sensors]\nlidar_rayz = 10\n", "lidar_rayz"),
        (VALID.replace("[truck]\nx_m = 5.0\ny_m = 15.0\n", ""), "truck"),
        (VALID + "\n[[obstacles]]\nvertices = [[0.0, 0.0], [1.0]]\n", "$.obstacles[0].vertices[1]"),
        (VALID + "\n[[obstacles]]\nvertices = [[0.0, 0.0], [1.0, 0.0]]\n", "$.obstacles[0]"),
        (
            VALID
            + "\n[[obstacles]]\nvertices = [[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]]\n",
            "$.obstacles[0].vertices",
        ),
        (
            VALID + "\n[[obstacles]]\nvertices = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]\n",
            "$.obstacles[0].vertices",
        ),
        (VALID + "\n[[obstacles]]\nx_m = 1.0\nwidth_m = 1.0\n", "$.obstacles[0]"),
        (VALID + "\n[sim]\nphysics_hz = 240\ncontrol_hz = 7\n", "$.sim.physics_hz"),
        (VALID + "\n[noise]\nrange_sigma_m = -0.1\n", "$.noise.range_sigma_m"),
        (VALID.replace('name = "bad"', 'name = "bad/name"'), "$.name"),
        ("name = [", "not valid TOML"),
    ],
)
def test_bad_file_names_the_file_and_the_field(tmp_path: Path, text: str, field: str) -> None:
    path = tmp_path / "broken.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as caught:
        load(str(path))
    message = str(caught.value)
    assert str(path) in message
    assert field in message


def test_the_valid_template_itself_loads(tmp_path: Path) -> None:
    # Shows the bad-file cases fail for their one defect, not for the template.
    path = tmp_path / "fine.toml"
    path.write_text(VALID, encoding="utf-8")
    assert load(str(path)).name == "bad"


def test_a_convex_polygon_in_either_order_loads(tmp_path: Path) -> None:
    path = tmp_path / "poly.toml"
    for vertices in (  # off the route, clear of the start
        "[[10.0, 0.0], [11.0, 0.0], [11.0, 1.0]]",
        "[[10.0, 0.0], [11.0, 1.0], [11.0, 0.0]]",
    ):
        path.write_text(VALID + f"\n[[obstacles]]\nvertices = {vertices}\n", encoding="utf-8")
        assert len(load(str(path)).obstacles[0].vertices) == 3


def test_unknown_scenario_name_lists_the_shipped_ones() -> None:
    with pytest.raises(ScenarioError, match="paper_static"):
        load("no_such_scenario")
