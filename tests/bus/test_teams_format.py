"""Several teams in one world (issue 14, item 6): the ``[[teams]]`` format, what each team's
processes see of it, and the one-line refusals (file, field path, what was expected)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import msgspec
import pytest

from bus_schemas.scenario import (
    IMPLICIT_TEAM,
    BoxSpec,
    Scenario,
    ScenarioError,
    builtin_names,
    load,
    load_agent_view,
    resolve,
)

TWO_TEAMS = resolve("two_teams")
TEXT = TWO_TEAMS.read_text(encoding="utf-8")


def refusal(tmp_path: Path, text: str) -> str:
    path = tmp_path / "world.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as caught:
        load(str(path))
    message = str(caught.value)
    assert message.startswith(f"{path}: ")
    assert "\n" not in message
    return message


def team_b_robot(field: str, value: str) -> str:
    """TEXT with ``field = value`` in team b's first robot (b_watcher)."""
    head = 'id = "b_watcher"\n'
    return TEXT.replace(head, f"{head}{field} = {value}\n" if field != "id" else f"id = {value}\n")


def test_each_team_is_a_one_team_world_of_its_own_box_truck_and_robots() -> None:
    sc = load(str(TWO_TEAMS))
    a, b = sc.team_worlds()
    assert (a.name, b.name) == ("a", "b")
    assert [r.id for r in a.scenario.team] == ["a_watcher", "a_pusher_l", "a_pusher_r"]
    assert [r.id for r in b.scenario.team] == ["b_watcher", "b_pusher_l", "b_pusher_r"]
    assert (b.scenario.box.x_m, b.scenario.truck.x_m) == (12.0, 17.0)
    assert a.scenario.box == BoxSpec() and a.scenario.truck.x_m == 5.0
    # the world's tables are shared
    assert a.scenario.obstacles == b.scenario.obstacles == sc.obstacles
    assert a.scenario.sensors == b.scenario.sensors == sc.sensors
    assert not a.scenario.teams and not b.scenario.teams
    assert [r.id for r in sc.world_team()] == [r.id for w in (a, b) for r in w.scenario.team]


def test_a_team_of_the_paper_is_paper_static_shifted_in_its_lane() -> None:
    """Team b is paper_static moved 12 m along x: what its processes see is that world."""
    paper = load("paper_static")
    b = load(str(TWO_TEAMS)).team_worlds()[1].scenario
    shift = [(round(r.x_m - 12.0, 9), r.y_m, r.role) for r in b.team]
    assert shift == [(r.x_m, r.y_m, r.role) for r in paper.team]
    assert (b.truck.x_m - 12.0, b.truck.y_m) == (paper.truck.x_m, paper.truck.y_m)


@pytest.mark.parametrize("name", [n for n in builtin_names() if not load(n).teams])
def test_a_scenario_without_teams_is_its_own_one_implicit_team(name: str) -> None:
    sc = load(name)
    ((team, world),) = sc.team_worlds()
    assert team == IMPLICIT_TEAM
    assert world is sc
    view = load_agent_view(name)
    robot = view.team[0].id
    assert view.for_robot(robot) == (IMPLICIT_TEAM, view)


def test_an_agent_sees_its_own_team_and_never_a_truck() -> None:
    view = load_agent_view(str(TWO_TEAMS))
    team, mine = view.for_robot("b_pusher_r")
    assert team == "b"
    assert [r.id for r in mine.team] == ["b_watcher", "b_pusher_l", "b_pusher_r"]
    assert mine.box.x_m == 12.0
    assert "truck" not in msgspec.structs.asdict(mine)
    assert not any("truck" in msgspec.structs.asdict(t) for t in view.teams)
    with pytest.raises(ValueError, match="nobody"):
        view.for_robot("nobody")


def test_a_team_may_bring_its_own_strategy_table() -> None:
    text = TEXT.replace('name = "b"\n', 'name = "b"\nstrategy = { turn_radius_m = 4.0 }\n').replace(
        "[[obstacles]]", "[strategy]\nturn_radius_m = 2.5\n\n[[obstacles]]", 1
    )
    sc = msgspec.convert(tomllib.loads(text), Scenario)
    a, b = sc.team_worlds()
    assert (a.scenario.strategy.turn_radius_m, b.scenario.strategy.turn_radius_m) == (2.5, 4.0)


@pytest.mark.parametrize(
    ("table", "text"),
    [
        ("truck", "[truck]\nx_m = 5.0\ny_m = 15.0\n"),
        ("box", "[box]\nx_m = 0.0\n"),
        ("robots", '[[robots]]\nid = "x"\ncapabilities = ["watch"]\nx_m = 30.0\ny_m = 0.0\n'),
        ("roles", "[roles]\npushers = 2\ngrace_s = 3.0\n"),
    ],
)
def test_a_scenario_with_teams_refuses_a_top_level_team_table(
    tmp_path: Path, table: str, text: str
) -> None:
    # before the first [[teams]]: a top-level table
    head, rest = TEXT.split("[[teams]]", 1)
    message = refusal(tmp_path, f"{head}{text}\n[[teams]]{rest}")
    assert f"`$.{table}` is given with `$.teams`" in message
    assert f"`$.teams[i].{table}`" in message


def test_a_one_team_scenario_still_needs_its_truck(tmp_path: Path) -> None:
    message = refusal(
        tmp_path,
        'name = "w"\n[robots.watcher]\nx_m=1\ny_m=0\n'
        "[robots.pusher_l]\nx_m=-0.55\ny_m=0.6\n[robots.pusher_r]\nx_m=-0.55\ny_m=-0.6\n",
    )
    assert "`$.truck` is missing" in message


def test_robot_ids_are_unique_across_the_world(tmp_path: Path) -> None:
    message = refusal(tmp_path, team_b_robot("id", '"a_watcher"'))
    assert "`$.teams[1].robots[0].id` ('a_watcher') is also `$.teams[0].robots[0].id`" in message
    assert "unique across the world" in message


def test_team_names_are_unique(tmp_path: Path) -> None:
    message = refusal(tmp_path, TEXT.replace('name = "b"', 'name = "a"'))
    assert "`$.teams[1].name` ('a') is also `$.teams[0].name`" in message


def test_a_team_name_is_one_key_chunk(tmp_path: Path) -> None:
    message = refusal(tmp_path, TEXT.replace('name = "b"', 'name = "b/x"'))
    assert "`$.teams[1].name`" in message


def test_a_team_lists_its_robots_not_the_fixed_three(tmp_path: Path) -> None:
    """The table form's ids (watcher, pusher_l, pusher_r) cannot be unique across teams."""
    b_as_table = TEXT.split('[[teams.robots]]\nid = "b_watcher"')[0].replace(
        '[[teams]]\nname = "b"', '[[teams]]\nname = "b"\nrobots = { watcher = {} }'
    )
    message = refusal(tmp_path, b_as_table)
    assert "Expected `array`, got `object` - at `$.teams[1].robots`" in message


def test_a_problem_of_one_team_names_the_field_in_that_team(tmp_path: Path) -> None:
    # b's watcher moved onto b's box
    text = team_b_robot("id", '"b_watcher"').replace("x_m = 13.5", "x_m = 12.0")
    message = refusal(tmp_path, text)
    assert "`$.teams[1].robots[0]` overlaps `$.teams[1].box`" in message


def test_a_team_role_problem_names_the_field_in_that_team(tmp_path: Path) -> None:
    message = refusal(
        tmp_path, TEXT.replace('role = "pusher_2"\n\n[[teams]]', 'role = "pusher_1"\n\n[[teams]]')
    )
    assert "`$.teams[0].robots[2].role` ('pusher_1') is also `$.teams[0].robots[1].role`" in message


def test_teams_do_not_start_on_each_other(tmp_path: Path) -> None:
    # b's box and robots moved into a's lane: b's box on a's box
    text = TEXT.replace("box = { x_m = 12.0, y_m = 0.0 }", "box = { x_m = 0.5, y_m = 0.0 }")
    message = refusal(tmp_path, text)
    assert "`$.teams[0].box` overlaps `$.teams[1].box`" in message
    assert "the teams' boxes to start apart" in message
    b_on_a = TEXT.replace("x_m = 13.5\ny_m = 0.0", "x_m = 1.5\ny_m = 0.1")
    message = refusal(tmp_path, b_on_a)
    assert "`$.teams[0].robots[0]` overlaps `$.teams[1].robots[0]`" in message, message
    assert "every other team's" in message


@pytest.mark.parametrize(
    "table",
    [
        "[disturbances.box]\nmass_kg = [5.0, 15.0]\n",
        "[disturbances.wheels]\nnoise_sigma = 0.05\n",
        "[[floor]]\nx_m = 0.0\ny_m = 5.0\nradius_m = 1.0\nground_mu = 0.3\n",
    ],
)
def test_floor_regions_and_disturbances_are_refused_with_teams(tmp_path: Path, table: str) -> None:
    head, rest = TEXT.split("[[teams]]", 1)
    text = f"{head}{table}\n[[teams]]{rest}"
    assert "`$.floor` / `$.disturbances` with `$.teams`" in refusal(tmp_path, text)
