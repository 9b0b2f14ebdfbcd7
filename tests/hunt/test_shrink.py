"""Shrinking on a synthetic predicate: a local minimum, the same one every time."""

from __future__ import annotations

from collections.abc import Sequence

from pushwatch.faults.plan import Drop, Duplicate, FaultPlan, Kill, Rule
from pushwatch.hunt.draw import Case
from pushwatch.hunt.shrink import candidates, shrink

PERCEPTION = "agent/watcher/perception"


def failing_case() -> Case:
    rules = [
        Rule(name="dup1", keys=["agent/*/state"], duplicate=Duplicate(probability=0.2)),
        Rule(name="drop2", keys=[PERCEPTION], start_s=0.0, end_s=64.0, drop=Drop(probability=0.8)),
        Rule(name="kill3", kill=Kill(process="pusher_l", at_s=5.0, restart_after_s=2.0)),
        Rule(name="drop4", keys=["agent/*/cmd"], drop=Drop(probability=0.1)),
    ]
    return Case(index=3, seed=11, plan=FaultPlan(rules=rules))


def fails(case: Case) -> bool:
    """The 'bug': a perception loss of at least 30 % while 20 s of simulation pass."""
    return any(
        r.drop is not None
        and r.keys == [PERCEPTION]
        and (r.drop.probability or 0.0) >= 0.3
        and r.window[0] <= 20.0 < r.window[1]
        for r in case.plan.rules
    )


def test_a_failing_case_shrinks_to_the_one_rule_that_matters() -> None:
    runs: list[Case] = []

    def still_fails(cases: Sequence[Case]) -> list[bool]:
        runs.extend(cases)
        return [fails(c) for c in cases]

    result = shrink(failing_case(), still_fails, budget=200, batch=2)
    assert result.minimal and fails(result.case)
    (rule,) = result.case.plan.rules
    assert rule.name == "drop2" and rule.drop is not None
    probability = rule.drop.probability or 0.0
    assert 0.3 <= probability < 0.4  # lowered as far as the halving and tenth steps reach
    start, end = rule.window
    assert start <= 20.0 < end and end - start <= 0.5  # the window bisected down to 20 s
    assert result.tried == len(runs) < 60
    assert result.steps[:3] == ("only rules dup1, drop2", "without dup1", "drop2: window [0, 32) s")
    # A local minimum: no neighbour still fails.
    assert not any(fails(c) for _, c in candidates(result.case))


def test_shrinking_is_deterministic_whatever_the_batch() -> None:
    def still_fails(cases: Sequence[Case]) -> list[bool]:
        return [fails(c) for c in cases]

    one = shrink(failing_case(), still_fails, budget=200, batch=1)
    two = shrink(failing_case(), still_fails, budget=200, batch=2)
    five = shrink(failing_case(), still_fails, budget=200, batch=5)
    assert one.case == two.case == five.case
    assert one.steps == two.steps == five.steps


def test_the_budget_bounds_the_runs_and_says_it_was_not_a_minimum() -> None:
    calls: list[int] = []

    def still_fails(cases: Sequence[Case]) -> list[bool]:
        calls.append(len(cases))
        return [fails(c) for c in cases]

    result = shrink(failing_case(), still_fails, budget=5, batch=2)
    assert sum(calls) == result.tried == 5 and not result.minimal
    assert fails(result.case)


def test_a_case_nothing_can_simplify_is_its_own_minimum() -> None:
    empty = Case(index=0, seed=0, plan=FaultPlan())
    result = shrink(empty, lambda cases: [True for _ in cases], budget=10)
    assert result.case == empty and result.minimal and result.tried == 0
