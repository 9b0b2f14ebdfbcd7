"""The schema of the ``/foxglove/scene`` channel: Foxglove's own SceneUpdate JSON Schema.

The schema is Foxglove's published file, ``schemas/jsonschema/SceneUpdate.json`` of
https://github.com/foxglove/foxglove-sdk, shipped unchanged as package data in
``pushwatch/viz/data/foxglove/`` with its MIT licence beside it (the ``README.md`` there says
which commit). It is not written by hand, so it cannot drift from what Foxglove reads:
``tests/viz/test_official_schema.py`` checks it, field by field, against the SceneUpdate schema
compiled into the installed foxglove-sdk (protobuf), and validates our scenes against it. Its
``title`` is :data:`SCENE_SCHEMA_NAME`, the name Foxglove's 3D panel recognises. It is read
once. The recorder and the live view register the channel with :func:`scene_schema_bytes`,
compact JSON with sorted keys: the bytes every recording carries, whatever the file's layout.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Any

from pushwatch.viz.package_data import load_json

__all__ = ["SCENE_SCHEMA_FILE", "SCENE_SCHEMA_NAME", "scene_schema", "scene_schema_bytes"]

SCENE_SCHEMA_NAME = "foxglove.SceneUpdate"
SCENE_SCHEMA_FILE = "foxglove/SceneUpdate.json"


@cache
def scene_schema() -> dict[str, Any]:
    """Foxglove's JSON Schema of ``foxglove.SceneUpdate``; one shared object: do not edit."""
    return load_json(SCENE_SCHEMA_FILE)


@cache
def scene_schema_bytes() -> bytes:
    """The schema as the recording stores it (sorted keys, no indent, UTF-8)."""
    return json.dumps(scene_schema(), sort_keys=True, ensure_ascii=False).encode()
