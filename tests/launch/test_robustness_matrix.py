"""The robustness matrix's worlds: each disturbance at its documented level (its shipped
scenario's table) put into every shipped scenario, each world one the launcher accepts."""

from __future__ import annotations

from pathlib import Path

import msgspec

from benchmarks.robustness_matrix import (
    DISTURBANCES,
    Outcome,
    Run,
    table,
    write_plans,
    write_worlds,
)
from bus_schemas.scenario import load, one_team_names
from pushwatch.faults import load as load_plan


def test_every_shipped_scenario_takes_every_disturbance_at_its_shipped_level(
    tmp_path: Path,
) -> None:
    kinds = ["none", *DISTURBANCES]
    worlds = write_worlds(one_team_names(), kinds, tmp_path)
    assert len(worlds) == len(one_team_names()) * len(kinds)
    for (scenario, kind), path in worlds.items():
        world = load(str(path))  # checked as the launcher checks it
        shipped = load(scenario)
        assert world.team == shipped.team and world.obstacles == shipped.obstacles
        if kind == "none":
            assert msgspec.structs.replace(world, name=shipped.name) == shipped
            continue
        source, path_in = DISTURBANCES[kind]
        here, there = msgspec.to_builtins(world), msgspec.to_builtins(load(source))
        for name in path_in:
            here, there = here[name], there[name]
        assert here == there and here  # the documented level, and not an empty one


def test_perception_loss_is_a_drop_rule_on_the_watchers_perception(tmp_path: Path) -> None:
    plans = write_plans([0.0, 0.4], tmp_path)
    assert plans[0.0] is None
    path = plans[0.4]
    assert path is not None
    (rule,) = load_plan(path).rules
    assert rule.keys == ["agent/watcher/perception"] and rule.drop is not None
    assert rule.drop.probability == 0.4


def test_the_table_shows_delivery_and_the_worst_figures_per_cell() -> None:
    runs = [Run("paper_static", "push", 0.4, seed) for seed in (1, 2)]
    outcomes = [
        Outcome(runs[0], True, "box delivered", 0.004, 0.02, None, 0, 0, 3.0),
        Outcome(runs[1], False, "time limit reached", 0.3, 0.7, None, 1, 0, 9.0),
    ]
    (row,) = table(outcomes).splitlines()[2:]
    assert row.split() == ["paper_static", "push", "40%", "1/2", "300.0", "700.0", "–", "1", "0"]
