"""Generic agents (issue 14): a robot's id and its role in the scenario decide what runs.

A team whose ids are not the table form's (``q1``, ``left``, ``right``, ``s1``): the world builds
one body per robot with the sensors its capabilities give, each robot's agent finds its crew
(watcher, partner) by role, and a robot id the scenario does not have is one line, exit 2.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from bus_schemas.scenario import load, load_agent_view
from bus_schemas.team import formation_pushers, robot_ids, with_capability
from pushwatch.nodes.agent_shell import crew_of, side_of
from sim.world import World

TEAM = """
name = "renamed"
[truck]
x_m = 5.0
y_m = 15.0

[[robots]]
id = "q1"
capabilities = ["watch"]
x_m = 1.5
y_m = 0.0
role = "watcher"

[[robots]]
id = "right"
capabilities = ["push"]
x_m = -0.55
y_m = -0.6
role = "pusher_2"

[[robots]]
id = "left"
capabilities = ["push"]
x_m = -0.55
y_m = 0.6
role = "pusher_1"

[[robots]]
id = "s1"
capabilities = ["watch"]
x_m = -3.0
y_m = 0.0
"""


@pytest.fixture
def team_file(tmp_path: Path) -> str:
    path = tmp_path / "renamed.toml"
    path.write_text(TEAM, encoding="utf-8")
    return str(path)


def header(tick: int) -> m.Header:
    return Sequencer("sim").header(tick, 0)


def test_the_world_builds_every_robot_of_the_team_with_its_sensors(team_file: str) -> None:
    scenario = load(team_file)
    world = World(scenario, seed=0)
    assert world.robot_names == robot_ids(scenario.team) == ("q1", "right", "left", "s1")
    assert with_capability(scenario.team, "watch") == ("q1", "s1")
    assert with_capability(scenario.team, "push") == ("right", "left")
    assert formation_pushers(scenario.team) == ("left", "right")  # pusher_1 is the left
    assert world.robot_pose("s1", header(0)).pose.x_m == -3.0
    scan = world.lidar("s1", header(0))  # a watch-only spare still carries its lidar
    assert scan.robot == "s1" and len(scan.ranges_m) == scenario.sensors.lidar_rays
    assert world.box_sensing("left", header(0)).robot == "left"
    assert {r.name for r in world.truth().robots} == {"q1", "right", "left", "s1"}


def test_robots_that_can_push_meet_the_box_whatever_their_ids(team_file: str) -> None:
    world = World(load(team_file), seed=0)
    # Both pushers drive forward into the box's rear edge: they push it (a robot that can only
    # watch would pass through it: its collision class comes from its capabilities).
    for _ in range(20):
        for robot in ("left", "right"):
            world.set_wheels(robot, 4.0, 4.0)
        world.advance()
    assert world.truth().box.x_m > 0.01


def test_each_robot_finds_its_crew_by_role(team_file: str) -> None:
    view = load_agent_view(team_file)
    left = crew_of(view, "left")
    assert (left.watcher, left.left, left.right) == ("q1", "left", "right")
    assert left.me.role == "pusher_1" and side_of("pusher_1") == "left"
    assert side_of(crew_of(view, "right").me.role) == "right"
    assert crew_of(view, "s1").me.role == "spare"
    assert crew_of(view, "q1").robots == ("q1", "right", "left", "s1")
    assert crew_of(view, "right").spec_of("left").y_m == 0.6


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            ["nobody"],
            "scenario renamed: no robot 'nobody' in its team (robots: q1, right, left, s1)",
        ),
        (["left", "--gone", "pusher_r"], "--gone pusher_r: no robot of scenario renamed's team"),
    ],
)
def test_an_agent_the_scenario_has_not_is_one_line_and_exit_2(
    team_file: str, argv: list[str], expected: str
) -> None:
    robot, *rest = argv
    cmd = [sys.executable, "-m", "pushwatch", "agent", robot, team_file, "--run-id", "x", *rest]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == f"pushwatch agent {robot}: {expected}"
