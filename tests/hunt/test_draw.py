"""Drawing cases: same seed ⇒ same cases, every plan and world valid, case i on its own."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import pytest

from bus_schemas.scenario import load as load_scenario
from bus_schemas.scenario import loads as load_scenario_text
from pushwatch.faults.plan import checked_against
from pushwatch.faults.plan import loads as load_plan
from pushwatch.faults.writer import dumps
from pushwatch.hunt.draw import draw_case, scenario_with
from pushwatch.hunt.space import load
from pushwatch.hunt.worldfile import scenario_toml

BASE = load_scenario("paper_static")


@pytest.mark.parametrize("space", ["survivable", "hostile"])
def test_the_same_seed_draws_the_same_cases_and_another_seed_others(space: str) -> None:
    s = load(space)
    first = [draw_case(s, BASE, 7, i, worlds=True) for i in range(30)]
    again = [draw_case(s, BASE, 7, i, worlds=True) for i in range(30)]
    other = [draw_case(s, BASE, 8, i, worlds=True) for i in range(30)]
    assert msgspec.json.encode(first) == msgspec.json.encode(again)
    assert all(a != b for a, b in zip(first, other, strict=True))
    assert len({c.seed for c in first}) == 30


def test_case_i_does_not_depend_on_the_cases_drawn_before_it() -> None:
    s = load("survivable")
    alone = draw_case(s, BASE, 3, 41)
    after = [draw_case(s, BASE, 3, i) for i in range(42)][-1]
    assert alone == after


@pytest.mark.parametrize("space", ["survivable", "hostile"])
def test_every_drawn_plan_and_world_is_valid_and_round_trips(space: str) -> None:
    s = load(space)
    kinds = set()
    for i in range(150):
        case = draw_case(s, BASE, 0, i, worlds=True)
        assert load_plan(dumps(case.plan)) == case.plan  # the plan validator's checks pass
        assert case.world is not None
        world = scenario_with(BASE, case.world, f"w{i}")
        assert load_scenario_text(scenario_toml(world), f"w{i}") == world  # scenario checks too
        kinds |= {r.action for r in case.plan.rules}
    assert kinds == {"drop", "delay", "duplicate", "reorder", "partition", "kill", "freeze"}


def test_drawn_values_stay_in_the_space() -> None:
    s = load("survivable")
    assert s.faults.drop is not None and s.faults.kill is not None and s.worlds is not None
    for i in range(200):
        case = draw_case(s, BASE, 1, i, worlds=True)
        assert 1 <= len({r.name.split("w")[0] for r in case.plan.rules}) <= 3
        for rule in case.plan.rules:
            if rule.drop is not None and rule.drop.probability is not None:
                low, high = s.faults.drop.probability
                assert low <= rule.drop.probability <= high
            if rule.kill is not None:
                assert rule.kill.restart_after_s is not None and rule.kill.restart_after_s <= 2.0
            if rule.partition is not None:
                start, end = rule.window
                assert end - start <= 3.0 + 1e-9
        assert case.world is not None
        truck = case.world.truck
        distance = math.hypot(truck.x_m - BASE.box.x_m, truck.y_m - BASE.box.y_m)
        assert 10.0 - 1e-6 <= distance <= 18.0 + 1e-6
        assert len(case.world.obstacles) <= 2


def test_without_worlds_the_scenario_keeps_its_own() -> None:
    assert draw_case(load("survivable"), BASE, 0, 0).world is None


DATA = Path(__file__).parent / "data"


@pytest.mark.parametrize("space", ["survivable", "hostile"])
def test_the_spaces_by_role_draw_paper_statics_cases_as_the_spaces_by_id_did(space: str) -> None:
    """The shipped spaces name robots by role (@watcher, @pushers, @spares); for paper_static
    that is the list they named by id before (kept in tests/hunt/data): the same cases."""
    by_role, by_id = load(space), load(DATA / f"{space}_by_id.toml")
    assert "@pushers" in msgspec.json.encode(by_role).decode()
    for i in range(200):
        assert draw_case(by_role, BASE, 5, i, worlds=True) == draw_case(
            by_id, BASE, 5, i, worlds=True
        )


@pytest.mark.parametrize("scenario", ["paper_static_3pushers", "paper_static_spare"])
@pytest.mark.parametrize("space", ["survivable", "hostile"])
def test_a_space_by_role_draws_the_scenarios_own_robots(space: str, scenario: str) -> None:
    base = load_scenario(scenario)
    team = {robot.id for robot in base.team}
    named: set[str] = set()
    for i in range(150):
        plan = draw_case(load(space), base, 0, i).plan
        assert load_plan(dumps(plan)) == plan
        checked_against(plan, base, f"case {i}")  # what `pushwatch run` holds a plan to
        for rule in plan.rules:
            for key in rule.keys or ():
                assert "@" not in key, key
            named |= set(rule.receivers or ())
            for act in (rule.kill, rule.freeze, rule.partition):
                if act is not None:
                    named.add(act.process)
    assert team <= named  # every robot, spares and the pusher between included
    assert named <= team | {"sim"}
