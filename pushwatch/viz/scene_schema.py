"""The schema of the ``/foxglove/scene`` channel: ``foxglove.SceneUpdate`` as JSON Schema.

The schema itself is package data, ``pushwatch/viz/data/scene_update.schema.json`` (draft
2020-12, internal ``$ref`` only), written from Foxglove's documented field lists for SceneUpdate
and its parts; its ``title`` is :data:`SCENE_SCHEMA_NAME`, the name Foxglove's 3D panel
recognises. It is read once. The recorder registers the channel with :func:`scene_schema_bytes`,
compact JSON with sorted keys: the bytes every recording carries, whatever the file's layout.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Any

from pushwatch.viz.package_data import load_json

__all__ = ["SCENE_SCHEMA_FILE", "SCENE_SCHEMA_NAME", "scene_schema", "scene_schema_bytes"]

SCENE_SCHEMA_NAME = "foxglove.SceneUpdate"
SCENE_SCHEMA_FILE = "scene_update.schema.json"


@cache
def scene_schema() -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of ``foxglove.SceneUpdate``; one shared object: do not edit."""
    return load_json(SCENE_SCHEMA_FILE)


@cache
def scene_schema_bytes() -> bytes:
    """The schema as the recording stores it (sorted keys, no indent, UTF-8)."""
    return json.dumps(scene_schema(), sort_keys=True, ensure_ascii=False).encode()
