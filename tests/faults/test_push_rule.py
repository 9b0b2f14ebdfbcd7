"""The fault plan's push rule: an external push on the box as a world fault. It loads and
writes back, names a bad field by its path, never reaches the message engine, and is checked
against the scenario it is to act in."""

from __future__ import annotations

from pathlib import Path

import pytest

from bus_schemas.scenario import Push
from bus_schemas.scenario import load as load_scenario
from pushwatch.faults import FaultEngine, FaultPlanError, dumps, load, loads
from pushwatch.faults.plan import plan_pushes_checked
from tests.faults.helpers import load_file

PUSHES = """
[[rule]]
name = "shove"
push = { at_s = 8.0, impulse_ns = 6.0, frame = "box", direction_rad = -1.5707963 }

[[rule]]
name = "loss"
keys = ["agent/watcher/perception"]
drop = { probability = 0.2 }

[[rule]]
name = "lean"
push = { at_s = 20.0, force_n = 20.0, duration_s = 1.0, x_m = 0.4, y_m = -0.8 }
"""


def test_push_rules_load_in_file_order_and_stay_out_of_the_message_rules() -> None:
    plan = loads(PUSHES)
    assert [name for name, _ in plan.pushes] == ["shove", "lean"]
    assert plan.pushes[1][1] == Push(at_s=20.0, force_n=20.0, duration_s=1.0, x_m=0.4, y_m=-0.8)
    assert [r.name for r in plan.message_rules] == ["loss"]
    assert plan.process_rules == ()
    assert [r.action for r in plan.rules] == ["push", "drop", "push"]
    assert loads(dumps(plan)) == plan


def test_a_plan_of_pushes_alone_leaves_every_message_alone() -> None:
    only = loads(PUSHES.split('[[rule]]\nname = "loss"')[0])
    for receiver in ("sim", "watcher", "pusher_l", "pusher_r"):
        assert not FaultEngine(only, 0, receiver).active


@pytest.mark.parametrize(
    ("rule", "expected"),
    [
        ("push = { at_s = 1.0 }", "`$.rule[0].push` needs exactly one of impulse_ns"),
        ("push = { at_s = 1.0, force_n = 3.0 }", "`$.rule[0].push.duration_s` is required with force_n"),
        ("push = { at_s = 1.0, impulse_ns = 0.0 }", "Expected `float` > 0.0 - at `$.rule[0].push.impulse_ns`"),
        ("push = { at_s = 1.0, impulse_ns = 1.0, frame = 'robot' }", "`$.rule[0].push.frame`"),
        ("push = { at_s = 1.0, impulse_ns = 1.0, mass = 3 }", "unknown field `mass` - at `$.rule[0].push`"),
        ("keys = ['**']\npush = { at_s = 1.0, impulse_ns = 1.0 }", "`$.rule[0].keys` does not apply to a push rule"),
        ("start_s = 2.0\npush = { at_s = 1.0, impulse_ns = 1.0 }", "`$.rule[0].start_s` does not apply to a push rule"),
        ("push = { at_s = 1.0, impulse_ns = 1.0 }\ndrop = { probability = 0.1 }", "`$.rule[0]` needs exactly one action"),
    ],
)  # fmt: skip
def test_a_bad_push_rule_is_one_line_naming_the_file_and_field(
    tmp_path: Path, rule: str, expected: str
) -> None:
    with pytest.raises(FaultPlanError) as caught:
        load_file(tmp_path, f'[[rule]]\nname = "p"\n{rule}\n')
    message = str(caught.value)
    assert expected in message and message.startswith(str(tmp_path)) and "\n" not in message


@pytest.mark.parametrize(
    ("push", "expected"),
    [
        ("at_s = 8.0, impulse_ns = 6.0, y_m = 2.0", "acts at (0, 2) in the box frame: expected a point on the box"),
        ("at_s = 8.0, impulse_ns = 80.0", "gives the box (10 kg at its lightest) 8 m/s"),
        ("at_s = 900.0, impulse_ns = 1.0", "`$.rule[0].push.at_s` (900) is not before `$.sim.max_time_s` (180)"),
    ],
)  # fmt: skip
def test_a_push_is_checked_against_the_scenario_it_acts_in(
    tmp_path: Path, push: str, expected: str
) -> None:
    path = tmp_path / "plan.toml"
    path.write_text(f'[[rule]]\nname = "p"\npush = {{ {push} }}\n')
    plan = load(path)  # the push's own fields are fine
    with pytest.raises(FaultPlanError) as caught:
        plan_pushes_checked(plan, load_scenario("paper_static"), path)
    message = str(caught.value)
    assert message.startswith(f"{path}: ") and expected in message
    assert message.endswith("(scenario paper_static)")


def test_the_shipped_push_plan_fits_the_paper_scenarios() -> None:
    plan = load("box_shoved")
    for scenario in ("paper_static", "paper_dynamic", "paper_static_heavy"):
        assert len(plan_pushes_checked(plan, load_scenario(scenario), "box_shoved")) == 2
