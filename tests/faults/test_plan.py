"""Fault plan files: good ones load, every bad field is named with the file and its path."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from bus_schemas.scenario import load as load_scenario
from pushwatch.faults import (
    FaultPlan,
    FaultPlanError,
    builtin_names,
    dumps,
    load,
    loads,
    process_faults,
    resolve,
)
from pushwatch.faults.plan import checked_against
from tests.faults.helpers import load_file, plan_file

SHIPPED = [
    "box_shoved",
    "burst_loss",
    "command_loss",
    "dup_reorder",
    "partition_in_auction",
    "perception_delay",
    "perception_loss_10",
    "perception_loss_30",
    "perception_loss_50",
    "pusher_freeze",
    "pusher_killed",
    "pusher_restart",
    "spare_killed_docking",
    "spare_takes_pusher",
    "spare_takes_watcher",
    "two_deaths",
    "watcher_killed",
    "watcher_killed_in_cut",
    "watcher_partition_3s",
    "watcher_restart",
]

COMPLETE = """
description = "every action once"
seed_offset = 7

[[rule]]
name = "loss"
keys = ["agent/watcher/perception"]
senders = ["watcher"]
receivers = ["pusher_l", "pusher_r"]
scope = "sender"
start_s = 5.0
end_s = 60
drop = { probability = 0.2 }

[[rule]]
name = "bursts"
keys = ["sim/*/pose"]
[rule.drop.gilbert_elliott]
p_good_to_bad = 0.05
p_bad_to_good = 0.25

[[rule]]
name = "lag"
keys = ["agent/**"]
delay = { ticks = 2, jitter_ticks = 1, ms = 200, jitter_ms = 50 }

[[rule]]
name = "twice"
keys = ["agent/*/state"]
duplicate = { probability = 0.1 }

[[rule]]
name = "swap"
keys = ["agent/*/state", "sim/$*/pose"]
reorder = { probability = 0.1, max_hold_ticks = 3 }

[[rule]]
name = "island"
start_s = 10
end_s = inf
partition = { process = "watcher", others = ["pusher_l"] }

[[rule]]
name = "crash"
kill = { process = "pusher_l", at_s = 10, restart_after_s = 2 }

[[rule]]
name = "hang"
freeze = { process = "pusher_r", at_s = 20, for_s = 1.5 }
"""


def test_the_shipped_plans_are_listed_and_load() -> None:
    assert builtin_names() == SHIPPED
    for name in SHIPPED:
        plan = load(name)
        assert plan.rules, name
        assert plan.description, name


def test_a_shipped_plan_by_name_is_a_file_in_the_package() -> None:
    path = resolve("perception_loss_30")
    assert path.name == "perception_loss_30.toml" and path.is_file()
    assert load(path) == load("perception_loss_30")


def test_the_shipped_plans_say_what_the_brief_asks() -> None:
    assert load("perception_loss_30").rules[0].drop.probability == 0.3  # type: ignore[union-attr]
    delay = load("perception_delay").rules[0].delay
    assert delay is not None and delay.ticks == 2 and delay.ms == 200.0
    (restart,) = process_faults(load("pusher_restart"))
    assert (restart.process, restart.action, restart.at_s, restart.until_s) == (
        "pusher_l",
        "kill",
        10.0,
        12.0,
    )
    (death,) = process_faults(load("watcher_killed"))
    assert (death.process, death.at_s, death.until_s) == ("watcher", 15.0, None)
    part = load("watcher_partition_3s").rules[0]
    assert part.window == (10.0, 13.0) and part.partition is not None


def test_a_complete_plan_decodes_every_field(tmp_path: Path) -> None:
    plan = load_file(tmp_path, COMPLETE)
    assert plan.seed_offset == 7
    assert [r.action for r in plan.rules] == [
        "drop", "drop", "delay", "duplicate", "reorder", "partition", "kill", "freeze"
    ]  # fmt: skip
    loss = plan.rules[0]
    assert loss.window == (5.0, 60.0) and loss.scope == "sender"
    assert loss.receiver_set == frozenset({"pusher_l", "pusher_r"})
    assert loss.reaches("pusher_l") and not loss.reaches("watcher")
    ge = plan.rules[1].drop.gilbert_elliott  # type: ignore[union-attr]
    assert ge is not None and (ge.loss_good, ge.loss_bad) == (0.0, 1.0)
    assert plan.rules[5].window == (10.0, math.inf) and plan.rules[5].key_exprs == ("**",)
    assert len(plan.message_rules) == 6 and len(plan.process_rules) == 2


def test_unset_receivers_leave_the_recorder_out() -> None:
    rule = loads('[[rule]]\nname = "x"\nkeys = ["**"]\ndrop = { probability = 1 }').rules[0]
    assert rule.receiver_set is None
    assert all(rule.reaches(p) for p in ("sim", "watcher", "spare_1")) and not rule.reaches(
        "recorder"
    )


def test_an_empty_file_is_the_empty_plan() -> None:
    assert loads("", "empty.toml") == FaultPlan.empty()
    assert FaultPlan.empty().rules == []


def test_dumps_round_trips(tmp_path: Path) -> None:
    plan = load_file(tmp_path, COMPLETE)
    text = dumps(plan, comment="round trip\nsecond line")
    assert text.startswith("# round trip\n# second line\n")
    assert loads(text, "again.toml") == plan
    for name in SHIPPED:
        assert loads(dumps(load(name))) == load(name)


def test_unknown_names_and_missing_files_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(
        FaultPlanError,
        match="unknown fault plan 'nope'; shipped fault plans: box_shoved, burst_loss",
    ):
        load("nope")
    with pytest.raises(FaultPlanError, match="does not exist"):
        load(tmp_path / "absent.toml")


RULE = '[[rule]]\nname = "r"\n'
DROP = RULE + 'keys = ["agent/**"]\n'

BAD: list[tuple[str, str, str]] = [
    # (plan text, field path the message must name, another word it must contain)
    ("seed = 1", "`seed`", "unknown field"),
    (DROP + "dorp = { probability = 0.1 }", "$.rule[0]", "`dorp`"),
    (DROP + "drop = { probability = 1.5 }", "$.rule[0].drop.probability", "<= 1.0"),
    (DROP + 'drop = { probability = "high" }', "$.rule[0].drop.probability", "float"),
    (DROP, "$.rule[0]", "exactly one action"),
    (DROP + "drop = { probability = 0.1 }\ndelay = { ticks = 1 }", "$.rule[0]", "drop, delay"),
    (RULE + "drop = { probability = 0.1 }", "$.rule[0].keys", "required"),
    (RULE + "keys = []\ndrop = { probability = 0.1 }", "$.rule[0].keys", "length"),
    (
        RULE + 'keys = ["pushwatch/r1/agent/x/cmd"]\ndrop = { probability = 0.1 }',
        "$.rule[0].keys[0]",
        "relative",
    ),
    (
        RULE + 'keys = ["sim/clock", "agent/wat cher"]\ndrop = { probability = 0.1 }',
        "$.rule[0].keys[1]",
        "not a key expression",
    ),
    (
        RULE + 'keys = ["agent//cmd"]\ndrop = { probability = 0.1 }',
        "$.rule[0].keys[0]",
        "not a key expression",
    ),
    (RULE + 'keys = ["alive/*"]\ndrop = { probability = 0.1 }', "$.rule[0].keys[0]", "liveliness"),
    (DROP + "receivers = []\ndrop = { probability = 0.1 }", "$.rule[0].receivers", "length"),
    (DROP + 'scope = "everyone"\ndrop = { probability = 0.1 }', "$.rule[0].scope", "everyone"),
    (
        DROP + "start_s = 5\nend_s = 5\ndrop = { probability = 0.1 }",
        "$.rule[0].end_s",
        "later than start_s",
    ),
    (DROP + "start_s = -1\ndrop = { probability = 0.1 }", "$.rule[0].start_s", ">= 0.0"),
    (
        DROP + "drop = { probability = 0.1 }\n" + DROP + "drop = { probability = 0.2 }",
        "$.rule[1].name",
        "already the name of `$.rule[0]`",
    ),
    (
        '[[rule]]\nname = "a b"\nkeys = ["**"]\ndrop = { probability = 0.1 }',
        "$.rule[0].name",
        "match",
    ),
    (DROP + "drop = { }", "$.rule[0].drop", "exactly one of probability or gilbert_elliott"),
    (
        DROP
        + "drop = { probability = 0.1, gilbert_elliott = { p_good_to_bad = 0.1, p_bad_to_good = 0.5 } }",
        "$.rule[0].drop",
        "exactly one of",
    ),
    (
        DROP + "drop = { gilbert_elliott = { p_good_to_bad = 0.1, p_bad_to_good = 2 } }",
        "$.rule[0].drop.gilbert_elliott.p_bad_to_good",
        "<= 1.0",
    ),
    (
        DROP + "drop = { gilbert_elliott = { p_bad_to_good = 0.5 } }",
        "$.rule[0].drop.gilbert_elliott",
        "p_good_to_bad",
    ),
    (DROP + "delay = { }", "$.rule[0].delay", "needs ticks"),
    (
        DROP + "delay = { ticks = 2, jitter_ticks = 3 }",
        "$.rule[0].delay.jitter_ticks",
        "must not exceed ticks",
    ),
    (DROP + "delay = { ticks = 2, jitter_ms = 3 }", "$.rule[0].delay.jitter_ms", "needs ms"),
    (DROP + "delay = { ticks = -1 }", "$.rule[0].delay.ticks", ">= 0"),
    (DROP + "delay = { ticks = 1.5 }", "$.rule[0].delay.ticks", "int"),
    (DROP + "duplicate = { }", "$.rule[0].duplicate", "probability"),
    (
        DROP + "reorder = { probability = 0.1, max_hold_ticks = 0 }",
        "$.rule[0].reorder.max_hold_ticks",
        ">= 1",
    ),
    (RULE + 'partition = { process = "bo ss" }', "$.rule[0].partition.process", "a robot's id"),
    (
        RULE + 'partition = { process = "watcher", others = ["sim", "watcher"] }',
        "$.rule[0].partition.others",
        "must not list",
    ),
    (
        RULE + 'senders = ["sim"]\npartition = { process = "watcher" }',
        "$.rule[0].senders",
        "does not apply to a partition",
    ),
    (
        DROP + 'kill = { process = "watcher", at_s = 3 }',
        "$.rule[0].keys",
        "does not apply to a kill",
    ),
    (
        RULE + 'start_s = 1\nkill = { process = "watcher", at_s = 3 }',
        "$.rule[0].start_s",
        "does not apply to a kill",
    ),
    (
        RULE + 'kill = { process = "watcher", at_s = 3, restart_after_s = 0 }',
        "$.rule[0].kill.restart_after_s",
        "> 0.0",
    ),
    (RULE + 'freeze = { process = "watcher", at_s = 3 }', "$.rule[0].freeze", "for_s"),
    (
        RULE + 'kill = { process = "watcher", at_s = 3, restart_after_s = 2 }\n'
        '[[rule]]\nname = "s"\nfreeze = { process = "watcher", at_s = 4, for_s = 1 }',
        "$.rule[1]",
        "overlaps `$.rule[0]`",
    ),
    (
        RULE + 'freeze = { process = "pusher_r", at_s = 50, for_s = 1 }\n'
        '[[rule]]\nname = "s"\nkill = { process = "pusher_r", at_s = 4 }',
        "$.rule[0]",
        "overlaps `$.rule[1]`",
    ),
    # The clock and the witness of a run are not killed: only agents.
    (RULE + 'kill = { process = "sim", at_s = 4 }', "$.rule[0].kill.process", "only agents"),
    (
        RULE + 'freeze = { process = "recorder", at_s = 4, for_s = 1 }',
        "$.rule[0].freeze.process",
        "only agents",
    ),
    ("seed_offset = 1.5", "$.seed_offset", "int"),
    ("rule = 3", "$.rule", "array"),
    ("[[rule]\n", "not valid TOML", "line"),
]


@pytest.mark.parametrize(
    ("text", "field", "word"), BAD, ids=[f"{i}:{b[1]}" for i, b in enumerate(BAD)]
)
def test_a_bad_field_is_named_with_the_file(
    tmp_path: Path, text: str, field: str, word: str
) -> None:
    path = plan_file(tmp_path, text)
    with pytest.raises(FaultPlanError) as err:
        load(path)
    message = str(err.value)
    assert message.startswith(f"{path}: "), message
    assert field in message, message
    assert word in message, message
    assert "\n" not in message and "Traceback" not in message


# A plan names robots by id; which ids there are is the scenario's (its team).
NAMES = [
    (RULE + 'partition = { process = "boss" }', "$.rule[0].partition.process", "'boss'"),
    (DROP + 'senders = ["pusher"]\ndrop = { probability = 0.1 }', "$.rule[0].senders[0]", "pusher"),
    (DROP + 'receivers = ["spare_1"]\ndrop = { probability = 0.1 }', "$.rule[0].receivers[0]", ""),
    (RULE + 'kill = { process = "spare_1", at_s = 4 }', "$.rule[0].kill.process", "spare_1"),
    (
        RULE + 'partition = { process = "watcher", others = ["spare_2"] }',
        "$.rule[0].partition.others[0]",
        "spare_2",
    ),
]


@pytest.mark.parametrize(("text", "field", "word"), NAMES)
def test_a_process_the_scenario_has_not_is_named_with_the_file(
    tmp_path: Path, text: str, field: str, word: str
) -> None:
    path = plan_file(tmp_path, text)
    plan = load(path)  # any robot id is a name a plan may use
    with pytest.raises(FaultPlanError) as err:
        checked_against(plan, load_scenario("paper_static"), path)
    message = str(err.value)
    assert message.startswith(f"{path}: `{field}` "), message
    assert word in message and "no process of scenario paper_static" in message
    assert "expected sim, recorder or a robot of its team (watcher, pusher_l, pusher_r)" in message


def test_a_plan_may_name_the_spare_of_a_team_that_has_one(tmp_path: Path) -> None:
    text = RULE + 'kill = { process = "spare_1", at_s = 4, restart_after_s = 2 }'
    plan = load(plan_file(tmp_path, text))
    assert checked_against(plan, load_scenario("paper_static_spare"), "p.toml") is plan


def test_different_plans_may_fault_the_same_process_at_different_times(tmp_path: Path) -> None:
    plan = load_file(
        tmp_path,
        RULE + 'kill = { process = "watcher", at_s = 3, restart_after_s = 2 }\n'
        '[[rule]]\nname = "s"\nfreeze = { process = "watcher", at_s = 5, for_s = 1 }',
    )
    assert [f.action for f in process_faults(plan)] == ["kill", "freeze"]
