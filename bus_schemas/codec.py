"""JSON wire codec and JSON Schema export. Encoders and decoders are built once and reused.

The wire encoding is JSON (via msgspec) so that an MCAP of the bus opens in Foxglove with every
channel decoded, and so that replay republishes exactly the recorded bytes.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Any, TypeVar

import msgspec

from bus_schemas import messages as m

T = TypeVar("T", bound=m.Struct)

SCHEMA_PREFIX = "pushwatch."
_ENCODER = msgspec.json.Encoder()


def encode(msg: m.Struct) -> bytes:
    return _ENCODER.encode(msg)


@cache
def decoder(kind: type[T]) -> msgspec.json.Decoder[T]:
    """The one validating decoder of a message type (cached: built once per process)."""
    return msgspec.json.Decoder(kind)


def decode(kind: type[T], payload: bytes | bytearray | memoryview) -> T:
    """Decode and validate; raises :class:`msgspec.ValidationError` / ``DecodeError``."""
    msg: T = decoder(kind).decode(payload)
    return msg


DecodeError = msgspec.DecodeError  # ValidationError is a subclass


def schema_name(kind: type[m.Struct]) -> str:
    return SCHEMA_PREFIX + kind.__name__


@cache
def json_schema(kind: type[m.Struct]) -> dict[str, Any]:
    """A self-contained JSON Schema (draft 2020-12) of one message type, with internal $refs."""
    schema = msgspec.json.schema(kind)
    root_ref = schema.pop("$ref")
    name = root_ref.rsplit("/", 1)[-1]
    defs = schema.pop("$defs")
    top = dict(defs[name])
    top["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    top["$id"] = schema_name(kind)
    top["$defs"] = {k: v for k, v in defs.items() if k != name}
    # The root's own name must stay resolvable for nested self-references.
    _retarget_refs(top, name)
    return top


def json_schema_bytes(kind: type[m.Struct]) -> bytes:
    return json.dumps(json_schema(kind), sort_keys=True).encode()


def _retarget_refs(node: Any, root_name: str) -> None:
    if isinstance(node, dict):
        if node.get("$ref") == f"#/$defs/{root_name}":
            node["$ref"] = "#"
        for value in node.values():
            _retarget_refs(value, root_name)
    elif isinstance(node, list):
        for value in node:
            _retarget_refs(value, root_name)


# --- which message type travels on which key (relative to the run prefix)
_BY_SUFFIX: dict[tuple[str, ...], type[m.Message]] = {
    ("sim", "clock"): m.ClockTick,
    ("sim", "*", "pose"): m.RobotPose,
    ("sim", "*", "lidar"): m.LidarScan,
    ("sim", "*", "target"): m.TargetSighting,
    ("sim", "*", "box"): m.BoxSensing,
    ("sim", "*", "end"): m.Event,
    ("truth", "state"): m.GroundTruth,
    ("truth", "world"): m.WorldDescription,
    ("truth", "summary"): m.RunSummary,
    ("agent", "*", "cmd"): m.WheelCommand,
    ("agent", "*", "state"): m.AgentState,
    ("agent", "*", "perception"): m.Perception,
    ("events", "*"): m.Event,
    ("faults", "*"): m.Event,
}


def type_for_key(key: str) -> type[m.Message] | None:
    """The message type of a full key ``pushwatch/<run>/...``, or None if it is not ours."""
    chunks = key.split("/")
    if len(chunks) < 3 or chunks[0] != "pushwatch":
        return None
    rest = tuple(chunks[2:])
    for pattern, kind in _BY_SUFFIX.items():
        if len(pattern) == len(rest) and all(
            p in ("*", c) for p, c in zip(pattern, rest, strict=True)
        ):
            return kind
    return None


def type_by_schema_name(name: str) -> type[m.Message] | None:
    for kind in m.MESSAGE_TYPES:
        if schema_name(kind) == name:
            return kind
    return None
