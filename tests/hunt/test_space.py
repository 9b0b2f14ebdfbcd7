"""Spaces: the shipped ones load; a bad one is one line naming the file and the field path."""

from __future__ import annotations

from pathlib import Path

import pytest

from bus_schemas.scenario import load as load_scenario
from pushwatch.hunt.space import SpaceError, builtin_names, for_scenario, load, loads

GOOD = """
[faults.drop]
keys = ["agent/watcher/perception"]
probability = [0.1, 0.5]
"""


def test_the_shipped_spaces_load_and_one_requires_delivery() -> None:
    assert {"survivable", "hostile"} <= set(builtin_names())
    survivable, hostile = load("survivable"), load("hostile")
    assert survivable.invariants.delivered is True and hostile.invariants.delivered is False
    assert survivable.worlds is not None and hostile.worlds is not None
    # The survivable space keeps to the README's tested levels.
    f = survivable.faults
    assert f.kill is not None and f.kill.restart_after_s[1] <= 2.0 and f.kill.for_good == 0.0
    assert f.partition is not None and f.partition.windows.length_s[1] <= 3.0
    assert f.drop is not None and f.drop.probability[1] <= 0.5


def test_a_minimal_space_loads() -> None:
    space = loads(GOOD, "mine.toml")
    assert [k for k, _ in space.faults.kinds()] == ["drop"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (GOOD.replace("[0.1, 0.5]", "[0.5, 0.1]"),
         "mine.toml: `$.faults.drop.probability` is a range [low, high]: low (0.5) must not exceed high (0.1)"),
        (GOOD.replace("[0.1, 0.5]", "[0.1, 1.5]"),
         "mine.toml: Expected `float` <= 1.0 - at `$.faults.drop.probability[1]`"),
        (GOOD + "colour = 3\n", "mine.toml: Object contains unknown field `colour` - at `$.faults.drop`"),
        (GOOD.replace('"agent/watcher/perception"', '"pushwatch/x/agent"'),
         "mine.toml: `$.faults.drop.keys[0]` ('pushwatch/x/agent') is relative to pushwatch/<run-id>/: leave the prefix out"),
        ("[faults.kill]\nprocesses = [\"sim\"]\nat_s = [1.0, 2.0]\nrestart_after_s = [1.0, 2.0]\n",
         "mine.toml: Expected a robot's id or one of @watcher, @pushers, @pusher_<i>, @spares, "
         "@robots (only agents are killed or frozen: not sim, recorder, launcher or view) - at "
         "`$.faults.kill.processes[0]`"),
        ("[faults.partition]\nprocesses = [\"@pusher\"]\n",
         "mine.toml: Expected sim, recorder, a robot's id (letters, digits, '_', '.', '-') or one "
         "of @watcher, @pushers, @pusher_<i>, @spares, @robots - at `$.faults.partition.processes[0]`"),
        (GOOD.replace('"agent/watcher/perception"', '"agent/@watcher perception"'),
         "mine.toml: `$.faults.drop.keys[0]` ('agent/@watcher perception') is not a key expression"),
        ("[faults]\ncount = [1, 2]\n",
         "mine.toml: `$.faults` names no fault kind with weight > 0 (drop, burst, delay, ...)"),
        (GOOD + "[worlds]\nobstacles = [0, 1]\ngates = [0, 2]\n",
         "mine.toml: `$.worlds.gates` must not exceed the obstacles' count (a gate is an obstacle pair)"),
        ("[faults\n", "mine.toml: not valid TOML"),
    ],
)  # fmt: skip
def test_a_bad_space_is_one_line_with_the_field_path(text: str, message: str) -> None:
    with pytest.raises(SpaceError) as err:
        loads(text, "mine.toml")
    assert str(err.value).startswith(message)
    assert "\n" not in str(err.value)


def test_an_unknown_space_lists_the_shipped_ones(tmp_path: Path) -> None:
    with pytest.raises(
        SpaceError, match="unknown space 'nope'; shipped spaces: hostile, survivable"
    ):
        load("nope")
    with pytest.raises(SpaceError, match="does not exist"):
        load(tmp_path / "missing.toml")


SPARE_TEAM = load_scenario("paper_static_spare")
KPUSH_TEAM = load_scenario("paper_static_3pushers")
BY_ROLE = """
[faults.drop]
keys = ["agent/@pushers/state", "agent/@watcher/perception"]
receivers = ["@pusher_2", "sim"]
probability = [0.1, 0.5]

[faults.kill]
processes = ["@spares", "@robots"]
at_s = [1.0, 2.0]
restart_after_s = [1.0, 2.0]
"""


def test_team_references_resolve_against_the_scenarios_team_in_order() -> None:
    three = for_scenario(loads(BY_ROLE, "mine.toml"), KPUSH_TEAM, "mine.toml")
    drop, kill = three.faults.drop, three.faults.kill
    assert drop is not None and kill is not None
    assert drop.keys == ["agent/pusher_1/state", "agent/pusher_2/state", "agent/pusher_3/state",
                         "agent/watcher/perception"]  # fmt: skip
    assert drop.receivers == ["pusher_2", "sim"]
    assert kill.processes == ["watcher", "pusher_1", "pusher_2", "pusher_3"]  # no spare: none
    spare = for_scenario(loads(BY_ROLE, "mine.toml"), SPARE_TEAM, "mine.toml").faults.kill
    assert spare is not None
    assert spare.processes == ["spare_1", "watcher", "pusher_l", "pusher_r"]  # each once


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[faults.kill]\nprocesses = [\"@spares\"]\nat_s = [1.0, 2.0]\nrestart_after_s = [1.0, 2.0]\n",
         "mine.toml: `$.faults.kill.processes` names nobody of scenario paper_static_3pushers's team"),
        ("[faults.partition]\nprocesses = [\"pusher_l\"]\n",
         "mine.toml: `$.faults.partition.processes[0]` ('pusher_l') is no process of scenario "
         "paper_static_3pushers: expected sim, recorder, a robot of its team (watcher, pusher_1, "
         "pusher_2, pusher_3) or @watcher, @pushers, @pusher_<i>, @spares, @robots"),
        ("[faults.partition]\nprocesses = [\"@pusher_4\"]\n",
         "mine.toml: `$.faults.partition.processes` names nobody of scenario paper_static_3pushers"),
    ],
)  # fmt: skip
def test_names_that_do_not_fit_the_team_are_one_line_before_any_case(
    text: str, message: str
) -> None:
    with pytest.raises(SpaceError) as err:
        for_scenario(loads(text, "mine.toml"), KPUSH_TEAM, "mine.toml")
    assert str(err.value).startswith(message)
    assert "\n" not in str(err.value)
