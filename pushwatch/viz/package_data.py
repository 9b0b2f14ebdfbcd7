"""The view's JSON files, shipped in ``pushwatch/viz/data/`` and read with importlib.resources.

They are package data (``[tool.setuptools.package-data]`` in pyproject.toml), so they are found
the same way from a checkout, an editable install or a wheel. Callers cache what they load.
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

__all__ = ["load_json"]

FOLDER = "data"


def load_json(name: str) -> dict[str, Any]:
    """``pushwatch/viz/data/<name>``: a JSON object, parsed (key order as in the file).

    ``name`` may name a file in a sub-folder, ``foxglove/SceneUpdate.json``."""
    path = resources.files("pushwatch.viz").joinpath(FOLDER, *name.split("/"))
    value = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(value, dict):
        raise ValueError(f"pushwatch/viz/{FOLDER}/{name}: not a JSON object")
    return value
