"""The same code run from other directories: copies of the source tree, and runs from each.

Same scenario + seed + plan ⇒ the same recorded payloads *wherever the code lives*: a hunt's
repro.sh on another machine, a Ray worker's working directory, a clone in /tmp. A copy here is
the tree under test (its working files, not only its last commit), in a folder of any name.

A copy must really be the code that runs: ``python -m`` puts the working directory first on
``sys.path`` (before PYTHONPATH), so a run started from inside another checkout runs *that*
checkout. :func:`run_from` therefore starts the run with the copy as both its working directory
and its PYTHONPATH, and :func:`ran_from` reads back, from the recording, which tree resolved
the shipped fault plan: the proof that the copy ran.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from tests.integration.runs import RunResult, pushwatch

# The source packages a run imports (pyproject.toml's packages), copied whole.
SOURCE_PACKAGES = ("bus_schemas", "agents", "sim", "pushwatch")
ROOT = Path(__file__).resolve().parents[2]  # the tree under test
_LEAVE_OUT = shutil.ignore_patterns("__pycache__", "*.pyc")


def copy_source_tree(dest: Path) -> Path:
    """A copy of the tree under test's source packages at ``dest`` (made, must not exist)."""
    dest.mkdir(parents=True)
    for package in SOURCE_PACKAGES:
        shutil.copytree(ROOT / package, dest / package, ignore=_LEAVE_OUT)
    return dest


def run_from(tree: Path, *argv: str) -> RunResult:
    """``pushwatch *argv`` with ``tree``'s code: from inside it, with it as PYTHONPATH."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return pushwatch(*argv, cwd=tree, env=env)


def ran_from(recording: Path) -> Path:
    """The tree whose shipped fault plan the run recorded (its ``faults`` metadata path)."""
    from pushwatch.recording.mcap_reader import read_metadata

    plan = Path(read_metadata(recording)["faults"]["path"])
    return plan.parents[3]  # <tree>/pushwatch/faults/plans/<plan>.toml
