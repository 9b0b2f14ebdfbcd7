"""Compile the project's modules to bytecode before anything is timed.

A user's interpreter reads cached bytecode: pip writes it for installed packages (ir-sim's
included), and Python writes it for an editable tree on the first import. An environment with
``PYTHONDONTWRITEBYTECODE`` set (this sandbox sets it) compiles every one of pushwatch's ~130
modules from source in every process it starts, ≈ 0.15 s of CPU each (cProfile: 625
``compile`` calls in one composed run), while the peer's cached bytecode is read as usual.
Compiling once up front (Python reads ``__pycache__`` even when it may not write it) times
what a user's second run costs, for us and the peer alike.
"""

from __future__ import annotations

import compileall
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("agents", "sim", "bus_schemas", "pushwatch", "tests/harness")


def compile_tree(root: Path = ROOT) -> None:
    """Write ``__pycache__`` for every module of the tree (already-current files are skipped)."""
    for package in PACKAGES:
        compileall.compile_dir(root / package, quiet=1)
