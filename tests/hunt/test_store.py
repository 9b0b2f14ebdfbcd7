"""The results store: JSON lines appended, read back to resume, a cut-off line dropped."""

from __future__ import annotations

from pathlib import Path

import pytest

from pushwatch.faults.plan import Drop, FaultPlan, Rule
from pushwatch.hunt.draw import Case
from pushwatch.hunt.store import RESULTS, Found, Outcome, Store, StoreError

META = {"scenario": "paper_static", "space": "survivable", "seed": 0, "worlds": False}


def outcome(i: int, failed: bool = False) -> Outcome:
    rule = Rule(name="drop1", keys=["agent/watcher/perception"], drop=Drop(probability=0.2))
    return Outcome(
        index=i, case=Case(index=i, seed=100 + i, plan=FaultPlan(rules=[rule])),
        returncode=0, report=None, error=None,
        violations=[Found(name="delivered", detail="not delivered")] if failed else [],
        determinism_checked=False, wall_s=1.0,
    )  # fmt: skip


def test_outcomes_are_read_back_as_appended(tmp_path: Path) -> None:
    store = Store(tmp_path)
    assert store.open(META) == {}
    store.append(outcome(0))
    store.append(outcome(2, failed=True))
    again = Store(tmp_path).open(META)
    assert again == {0: outcome(0), 2: outcome(2, failed=True)}
    assert again[2].failed and not again[0].failed


def test_a_line_cut_off_by_an_interruption_is_dropped_and_the_case_runs_again(
    tmp_path: Path,
) -> None:
    store = Store(tmp_path)
    store.open(META)
    store.append(outcome(0))
    store.append(outcome(1))
    path = tmp_path / RESULTS
    whole = path.read_bytes()
    path.write_bytes(whole[:-20])  # killed while writing case 1's line
    resumed = Store(tmp_path)
    assert set(resumed.open(META)) == {0}
    resumed.append(outcome(1))
    assert set(Store(tmp_path).open(META)) == {0, 1}
    assert path.read_bytes() == whole


def test_a_folder_holding_another_hunt_is_refused(tmp_path: Path) -> None:
    Store(tmp_path).open(META)
    with pytest.raises(StoreError, match=r"holds another hunt \(differs in seed\)"):
        Store(tmp_path).open({**META, "seed": 1})
