"""The test-only weakening: off unless its variable names a known fail safe."""

from __future__ import annotations

import pytest

from pushwatch.nodes.test_only import WEAKEN_ENV, WeakenError, disabled_failsafes


def test_nothing_is_disabled_without_the_variable() -> None:
    assert disabled_failsafes({}) == frozenset()
    assert disabled_failsafes({WEAKEN_ENV: ""}) == frozenset()


def test_the_variable_names_the_fail_safes_it_disables() -> None:
    assert disabled_failsafes({WEAKEN_ENV: "box_lost"}) == {"box_lost"}
    both = {WEAKEN_ENV: "box_lost, agreement"}
    assert disabled_failsafes(both) == {"box_lost", "agreement"}
    with pytest.raises(WeakenError, match="unknown fail safe stale"):
        disabled_failsafes({WEAKEN_ENV: "box_lost,stale"})
