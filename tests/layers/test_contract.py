"""The layer contract in pyproject.toml holds for the tree, and a violation breaks it.

The contract is checked by import-linter (`make lint`); these tests show that it is not a
contract that cannot fail: a copy of the tree with one forbidden import added is refused, with
the broken contract named.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("bus_schemas", "agents", "sim", "pushwatch")
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def lint_imports(tree: Path) -> subprocess.CompletedProcess[str]:
    # The copy shadows the installed tree; a wide console keeps each verdict on its line.
    env = {**os.environ, "PYTHONPATH": str(tree), "COLUMNS": "400"}
    return subprocess.run(
        [str(LINT_IMPORTS), "--config", str(tree / "pyproject.toml"), "--no-cache"],
        cwd=tree, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    for package in PACKAGES:
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("*.pyc"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def add_import(tree: Path, module: str, statement: str) -> None:
    path = tree / (module.replace(".", "/") + ".py")
    path.write_text(path.read_text() + f"\n{statement}  # deliberate violation\n")


def test_the_tree_keeps_every_contract(tree: Path) -> None:
    result = lint_imports(tree)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "broken" in result.stdout and "0 broken" in result.stdout


@pytest.mark.parametrize(
    ("module", "statement", "contract"),
    [
        ("agents.strategy.pusher", "import sim.world", "layers"),
        ("agents.strategy.pusher", "import pushwatch.bus.zenoh_bus", "layers"),
        ("sim.world", "import agents.strategy", "layers"),
        ("bus_schemas.keys", "import numpy", "the contract imports msgspec"),
        ("agents.strategy.wheels", "import random", "the strategy is pure"),
        ("pushwatch.nodes.pusher", "import zenoh", "zenoh enters through"),
        ("pushwatch.analysis.metrics", "import mcap.reader", "mcap enters through"),
        ("pushwatch.nodes.view", "import foxglove", "foxglove (the SDK) enters through"),
        ("pushwatch.launch.sweep", "import ray", "ray enters through"),
    ],
)
def test_a_forbidden_import_breaks_its_contract(
    tree: Path, module: str, statement: str, contract: str
) -> None:
    add_import(tree, module, statement)
    result = lint_imports(tree)
    assert result.returncode != 0, result.stdout
    broken = [line for line in result.stdout.splitlines() if " BROKEN" in line]
    assert any(line.startswith(contract) for line in broken), result.stdout
