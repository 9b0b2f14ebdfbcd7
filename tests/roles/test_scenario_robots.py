"""Robots with capabilities in the scenario (issue 14, item 1): ``[[robots]]`` lists a team;
the table form (``[robots.watcher]`` …) every shipped scenario uses means exactly what it meant.

A bad team is refused with one line naming the file, the field path and what was expected.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import msgspec
import pytest

from bus_schemas import scenario_checks
from bus_schemas.scenario import (
    RobotSpec,
    Scenario,
    ScenarioError,
    builtin_names,
    load,
    load_agent_view,
    loads,
    loads_agent_view,
    resolve,
)
from pushwatch.hunt.worldfile import scenario_toml

WORLD = """
name = "team"
[truck]
x_m = 5.0
y_m = 15.0
"""
# A team of k > 2 pushers does without re-centring (on by default: scenario_checks).
K_TEAM = "[strategy]\nrecentre = false\n[roles]\npushers = 3\n"
# The paper's three robots, written as a team.
THREE = """
[[robots]]
id = "watcher"
capabilities = ["watch"]
x_m = 1.5
y_m = 0.0
role = "watcher"

[[robots]]
id = "pusher_l"
capabilities = ["push"]
x_m = -0.55
y_m = 0.6
role = "pusher_1"

[[robots]]
id = "pusher_r"
capabilities = ["push"]
x_m = -0.55
y_m = -0.6
role = "pusher_2"
"""


def robot(id_: str, capabilities: str, x_m: float, y_m: float, role: str = "") -> str:
    role_line = f'role = "{role}"\n' if role else ""
    return (
        f'\n[[robots]]\nid = "{id_}"\ncapabilities = [{capabilities}]\n'
        f"x_m = {x_m}\ny_m = {y_m}\n{role_line}"
    )


SPARE = robot("spare_1", '"watch", "push"', -2.0, 0.0)


def refusal(tmp_path: Path, text: str) -> str:
    path = tmp_path / "team.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as caught:
        load(str(path))
    message = str(caught.value)
    assert message.startswith(f"{path}: ")
    assert "\n" not in message
    return message


def every_problem(text: str) -> list[str]:
    """Every problem of a team the decoder takes (load reports only the first)."""
    return list(scenario_checks.problems(msgspec.convert(tomllib.loads(text), Scenario)))


# ---------------------------------------------------------------- today's scenarios unchanged


TABLE_FORM = [
    n
    for n in builtin_names()
    if isinstance(tomllib.loads(resolve(n).read_text()).get("robots"), dict)
]


def test_the_shipped_teams_are_the_table_form_ones_and_the_spare_scenarios() -> None:
    spares = ["paper_static_spare", "paper_static_two_spares"]
    # and k pushers (issue 14.5), and several teams (14.6: [[teams]], no top-level robots)
    listed = ["paper_static_3pushers", *spares, "two_teams", "two_teams_dynamic"]
    assert sorted(set(builtin_names()) - set(TABLE_FORM)) == listed
    team = load("paper_static_spare").team
    assert [(r.id, r.role) for r in team] == [
        ("watcher", "watcher"), ("pusher_l", "pusher_1"), ("pusher_r", "pusher_2"),
        ("spare_1", "spare"),
    ]  # fmt: skip
    two = load("paper_static_two_spares").team
    assert [(r.id, r.role) for r in two] == [*((r.id, r.role) for r in team), ("spare_2", "spare")]


@pytest.mark.parametrize("name", TABLE_FORM)
def test_every_shipped_table_form_scenario_means_the_three_fixed_robots(name: str) -> None:
    scenario = load(name)
    raw = tomllib.loads(resolve(name).read_text())["robots"]
    starts = scenario.robots
    for process in ("watcher", "pusher_l", "pusher_r"):
        pose = getattr(starts, process)
        assert (pose.x_m, pose.y_m) == (raw[process]["x_m"], raw[process]["y_m"])
    assert [(r.id, r.capabilities, r.role) for r in scenario.team] == [
        ("watcher", ["watch"], "watcher"),
        ("pusher_l", ["push"], "pusher_1"),
        ("pusher_r", ["push"], "pusher_2"),
    ]
    assert [(r.x_m, r.y_m, r.theta_rad) for r in scenario.team] == [
        (p.x_m, p.y_m, p.theta_rad) for p in (starts.watcher, starts.pusher_l, starts.pusher_r)
    ]
    assert scenario.roles.pushers == 2
    # Written back, the table stays a table (a hunt's world file reads back as it was).
    assert msgspec.to_builtins(scenario)["robots"] == msgspec.to_builtins(starts)
    assert loads(scenario_toml(scenario), name) == scenario
    assert load_agent_view(name).robots == starts


def test_the_paper_team_as_a_list_is_the_paper_table() -> None:
    team = loads(WORLD + THREE, "team.toml")
    table = loads(
        WORLD
        + "[robots.watcher]\nx_m = 1.5\ny_m = 0.0\n[robots.pusher_l]\nx_m = -0.55\ny_m = 0.6\n"
        + "[robots.pusher_r]\nx_m = -0.55\ny_m = -0.6\n",
        "table.toml",
    )
    assert team.robots == table.robots
    assert team.team == table.team
    assert loads(scenario_toml(team), "again.toml") == team
    assert loads_agent_view(WORLD + THREE, "team.toml").team == team.team


def test_a_robot_without_a_role_is_a_spare() -> None:
    spec = msgspec.convert(
        {"id": "r4", "capabilities": ["push"], "x_m": 0.0, "y_m": 0.0}, RobotSpec
    )
    assert spec.role == "spare"


# ---------------------------------------------------------------- what a team may say


def test_a_valid_team_with_a_spare_passes_every_check() -> None:
    assert every_problem(WORLD + THREE + SPARE) == []


def test_a_team_leaving_a_role_vacant_is_refused_until_the_auction_is_wired(
    tmp_path: Path,
) -> None:
    text = WORLD + THREE.replace('role = "pusher_2"\n', "") + SPARE
    message = refusal(tmp_path, text)
    assert "`$.robots`: no robot holds pusher_2 at the start" in message
    assert "until the role auction is wired into the agents (issue 14)" in message


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (
            robot("pusher_l", '"push"', -2.0, 0.0),
            "`$.robots[3].id` ('pusher_l') is also `$.robots[1].id`: expected every robot's "
            "id to be unique",
        ),
        (
            robot("sim", '"push"', -2.0, 0.0),
            "`$.robots[3].id` ('sim') is a process's own name",
        ),
        (
            robot("r4", '"push", "push"', -2.0, 0.0),
            "`$.robots[3].capabilities` lists a capability twice",
        ),
        (
            robot("r4", '"push"', -2.0, 0.0, role="pusher_3"),
            "`$.robots[3].role` ('pusher_3') is not a role of this team (pusher 3 of "
            "`$.roles.pushers` = 2): expected one of pusher_1, pusher_2, watcher or spare",
        ),
        (
            robot("r4", '"push"', -2.0, 0.0, role="pusher_2"),
            "`$.robots[3].role` ('pusher_2') is also `$.robots[2].role`: expected each role "
            "held by one robot at the start",
        ),
        (
            robot("r4", '"push"', 1.5, 0.1),
            "`$.robots[0]` overlaps `$.robots[3]` by 0.2 m: expected the robots to start apart",
        ),
    ],
)
def test_a_bad_team_is_refused_naming_the_field(tmp_path: Path, extra: str, expected: str) -> None:
    assert expected in refusal(tmp_path, WORLD + THREE + extra)


def test_a_role_the_capabilities_do_not_allow_is_refused(tmp_path: Path) -> None:
    text = WORLD + THREE.replace('capabilities = ["watch"]', 'capabilities = ["push"]')
    assert (
        "`$.robots[0].role` ('watcher') needs the capability 'watch', which "
        "`$.robots[0].capabilities` (push) lacks" in refusal(tmp_path, text)
    )


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ('colour = "red"\n', "Object contains unknown field `colour` - at `$.robots[2]`"),
        ('role = "boss"\n', "at `$.robots[2].role`"),
    ],
)
def test_a_malformed_robot_is_refused_by_the_decoder(
    tmp_path: Path, extra: str, expected: str
) -> None:
    text = WORLD + THREE.replace('role = "pusher_2"\n', extra)
    assert expected in refusal(tmp_path, text)


def test_a_capability_outside_the_known_ones_is_refused(tmp_path: Path) -> None:
    text = WORLD + THREE.replace('capabilities = ["watch"]', 'capabilities = ["fly"]')
    assert "at `$.robots[0].capabilities[0]`" in refusal(tmp_path, text)


def test_k_pushers_open_more_pusher_roles() -> None:
    # pusher_3 at y = 0 between pusher_1 (+0.6) and pusher_2 (-0.6): out of order across the box.
    text = WORLD + K_TEAM + THREE + robot("r4", '"push"', -0.55, 0.0, "pusher_3")
    problems = every_problem(text)
    assert len(problems) == 1
    assert problems[0].startswith("`$.robots`: r4 (pusher_3) is not right of pusher_r (pusher_2)")
    ordered = THREE.replace('y_m = -0.6\nrole = "pusher_2"', 'y_m = -0.6\nrole = "pusher_3"')
    text = WORLD + K_TEAM + ordered + robot("r4", '"push"', -0.55, 0.0, "pusher_2")
    assert every_problem(text) == []  # a runnable team of three pushers (issue 14.5)


def test_k_pushers_refuse_what_they_do_not_do() -> None:
    ordered = THREE.replace('y_m = -0.6\nrole = "pusher_2"', 'y_m = -0.6\nrole = "pusher_3"')
    team = WORLD + K_TEAM + ordered + robot("r4", '"push"', -0.55, 0.0, "pusher_2")
    assert every_problem(team + SPARE) == []  # a spare may take pusher i of k over
    eq13 = every_problem(
        team.replace("recentre = false", 'recentre = false\nturn_model = "paper_eq13"')
    )
    assert len(eq13) == 1 and eq13[0].startswith("`$.strategy.turn_model` ('paper_eq13')")
    # Re-centring (on by default) reads an edge the pushers between the outer two never see.
    default = every_problem(team.replace("[strategy]\nrecentre = false\n", ""))
    assert len(default) == 1 and default[0].startswith("`$.strategy.recentre` (true)")
