"""Worlds that cannot be right are refused at load (issue 11, item 6), each with one line
naming the file, the field path and what was expected; worlds that can be right still load.

The first cases are the ones a user measured being accepted: an obstacle on a start pose or on
the truck, pushers overlapping, the truck on the box ("delivered" at 0.0 s), a robot radius of
1000 m, a box mass of 1e-300 kg (the box pose became NaN).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bus_schemas.scenario import (
    ScenarioError,
    builtin_names,
    load,
    load_agent_view,
    loads_as_recorded,
)

# The paper's start: box at the origin (x ∈ [-0.4, 0.4], y ∈ [-0.8, 0.8]), pushers touching its
# rear edge, the watcher ahead, the truck (4 m along x, 2 m across) at (5, 15).
VALID = """
name = "world"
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


def obstacle(x_m: float, y_m: float, size_m: float) -> str:
    return f"\n[[obstacles]]\nx_m = {x_m}\ny_m = {y_m}\nwidth_m = {size_m}\nheight_m = {size_m}\n"


def moved(text: str, table: str, x_m: float, y_m: float) -> str:
    """``text`` with the pose of ``[table]`` (e.g. "robots.pusher_r", "truck") replaced."""
    head = f"[{table}]\n"
    start = text.index(head) + len(head)
    end = text.index("\n[", start) + 1 if "\n[" in text[start:] else len(text)
    return text[:start] + f"x_m = {x_m}\ny_m = {y_m}\n" + text[end:]


def refusal(tmp_path: Path, text: str) -> str:
    path = tmp_path / "world.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as caught:
        load(str(path))
    message = str(caught.value)
    assert message.startswith(f"{path}: ")
    assert "\n" not in message
    return message


def loads_fine(tmp_path: Path, text: str) -> None:
    path = tmp_path / "world.toml"
    path.write_text(text, encoding="utf-8")
    assert load(str(path)).name == "world"


def test_the_template_is_a_valid_world(tmp_path: Path) -> None:
    loads_fine(tmp_path, VALID)


# ---------------------------------------------------------------------- what the user measured


def test_an_obstacle_on_a_start_pose_is_refused(tmp_path: Path) -> None:
    message = refusal(tmp_path, VALID + obstacle(-0.55, 0.6, 0.2))
    assert "`$.robots.pusher_l` overlaps `$.obstacles[0]`" in message
    assert "expected the start to be clear of every obstacle" in message


def test_an_obstacle_on_the_watcher_is_refused(tmp_path: Path) -> None:
    clear = obstacle(1.6, 5.0, 0.8)  # paper_static's: index 0 is fine, index 1 is not
    message = refusal(tmp_path, VALID + clear + obstacle(1.7, 0.1, 0.5))
    assert "`$.robots.watcher` overlaps `$.obstacles[1]`" in message


def test_an_obstacle_on_the_truck_is_refused(tmp_path: Path) -> None:
    message = refusal(tmp_path, VALID + obstacle(6.0, 15.5, 0.8))
    assert "`$.obstacles[0]` overlaps `$.truck`" in message


def test_overlapping_pushers_are_refused(tmp_path: Path) -> None:
    message = refusal(tmp_path, moved(VALID, "robots.pusher_r", -0.55, 0.5))
    assert "`$.robots.pusher_l` overlaps `$.robots.pusher_r` by 0.2 m" in message
    assert "expected the robots to start apart" in message
    assert "robots are circles of radius `$.robot.radius_m` = 0.15 m" in message


def test_the_truck_on_the_box_is_refused(tmp_path: Path) -> None:
    message = refusal(tmp_path, moved(VALID, "truck", 0.0, 0.0))
    assert "`$.box` overlaps `$.truck`" in message


def test_a_box_inside_the_goal_radius_is_refused(tmp_path: Path) -> None:
    # The truck beside the box, touching nothing, but its centre within a 4 m goal radius.
    text = moved(VALID, "truck", 0.0, 3.0) + "\n[sim]\ngoal_distance_m = 4.0\n"
    message = refusal(tmp_path, text)
    assert "`$.box` starts 3 m from the truck's centre" in message
    assert "`$.sim.goal_distance_m` (4 m)" in message
    assert "expected it to start outside the goal radius" in message


def test_a_robot_radius_of_1000_m_is_refused(tmp_path: Path) -> None:
    message = refusal(tmp_path, VALID + "\n[robot]\nradius_m = 1000.0\n")
    assert "`$.robot.radius_m`" in message
    assert "<= 2.0" in message


def test_a_box_of_1e_300_kg_is_refused(tmp_path: Path) -> None:
    message = refusal(tmp_path, VALID + "\n[box]\nmass_kg = 1e-300\n")
    assert "`$.box.mass_kg`" in message
    assert ">= 0.1" in message


def test_agents_refuse_out_of_bound_hardware_too(tmp_path: Path) -> None:
    """Agents decode the same file through AgentView: the same field bounds apply."""
    path = tmp_path / "world.toml"
    path.write_text(VALID + "\n[robot]\nradius_m = 1000.0\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"\$\.robot\.radius_m"):
        load_agent_view(str(path))


# ---------------------------------------------------------------------- the other checks


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (moved(VALID, "robots.watcher", 0.2, 0.0), "`$.robots.watcher` overlaps `$.box`"),
        (moved(VALID, "robots.pusher_l", -0.5, 0.6), "`$.robots.pusher_l` overlaps `$.box`"),
        (moved(VALID, "robots.watcher", 5.0, 14.0), "`$.robots.watcher` overlaps `$.truck`"),
        (VALID + obstacle(0.0, 1.0, 0.6), "`$.box` overlaps `$.obstacles[0]`"),
        (VALID + "\n[robot]\naxle_m = 0.5\n", "`$.robot.axle_m` (0.5) must be at most"),
        (
            VALID + "\n[robot]\nwheel_radius_m = 0.5\nphi_max_radps = 100.0\n",
            "`$.sim.physics_hz` (240) is too coarse for the robots' top speed (50 m/s",
        ),
        (VALID + "\n[box]\nground_mu = 60.0\n", "`$.box.ground_mu`"),
        (VALID + "\n[box]\nwidth_m = 0.0\n", "`$.box.width_m`"),
        (VALID + "\n[sim]\nmax_time_s = 1e7\n", "`$.sim.max_time_s`"),
        (VALID + "\n[sim]\ncollision_slop_m = 0.5\n", "`$.sim.collision_slop_m`"),
        (VALID + "\n[noise]\npose_sigma_m = 1e6\n", "`$.noise.pose_sigma_m`"),
        (VALID + "\n[sensors]\nlidar_range_m = 1e6\n", "`$.sensors.lidar_range_m`"),
        (VALID + "\n[robot]\nmass_kg = 0.0\n", "`$.robot.mass_kg`"),
    ],
)
def test_a_world_that_cannot_be_right_is_refused(tmp_path: Path, text: str, expected: str) -> None:
    assert expected in refusal(tmp_path, text)


def test_the_first_problem_is_reported_a_malformed_obstacle_before_where_it_stands(
    tmp_path: Path,
) -> None:
    bad_shape = "\n[[obstacles]]\nx_m = -0.55\ny_m = 0.6\nwidth_m = 0.2\n"  # on a pusher, too
    assert "`$.obstacles[0]` needs either width_m and height_m" in refusal(
        tmp_path, VALID + bad_shape
    )


# ---------------------------------------------------------------------- what may be


def test_obstacles_may_overlap_each_other(tmp_path: Path) -> None:
    """A wall or an L built of convex pieces: pymunk takes convex polygons only."""
    wall = obstacle(7.0, 1.0, 0.3) + obstacle(7.0, 1.25, 0.3) + obstacle(7.2, 1.25, 0.3)
    ell = "\n[[obstacles]]\nvertices = [[7.0, 3.0], [9.0, 3.0], [9.0, 3.3], [7.0, 3.3]]\n"
    loads_fine(tmp_path, VALID + wall + ell)


def test_touching_is_not_overlapping(tmp_path: Path) -> None:
    # The pushers touch the box's rear edge (as in every shipped scenario) and each other, the
    # watcher touches the box's front edge, the box touches an obstacle beside it.
    text = moved(VALID, "robots.pusher_r", -0.55, 0.3)
    text = moved(text, "robots.watcher", 0.55, 0.0)
    loads_fine(tmp_path, text + obstacle(0.0, 1.1, 0.6))


@pytest.mark.parametrize("name", builtin_names())
def test_every_shipped_scenario_passes_the_checks(name: str) -> None:
    assert load(name).name == name


def test_a_recorded_world_that_todays_checks_refuse_is_still_read_as_recorded() -> None:
    """resim re-runs a recording's own scenario; one recorded before a check was added gives
    that check's words as a note, not a refusal (and field bounds still hold)."""
    text = moved(VALID, "truck", 0.0, 3.0) + "\n[sim]\ngoal_distance_m = 4.0\n"
    scenario, problem = loads_as_recorded(text, "old.mcap#scenario")
    assert scenario.sim.goal_distance_m == 4.0
    assert problem is not None and problem.startswith("old.mcap#scenario: ")
    assert "expected it to start outside the goal radius" in problem
    assert loads_as_recorded(VALID, "new.mcap#scenario")[1] is None
    with pytest.raises(ScenarioError):
        loads_as_recorded(VALID + "\n[box]\nmass_kg = 1e-300\n", "bad.mcap#scenario")
