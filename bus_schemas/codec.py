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
from bus_schemas.keys import TEAM_ROOT, relative_key

T = TypeVar("T", bound=m.Struct)

SCHEMA_PREFIX = "pushwatch."
_ENCODER = msgspec.json.Encoder()


class EncodeError(ValueError):
    """A message that no receiver would accept: a number that is not finite, out of bounds."""


def encode(msg: m.Struct) -> bytes:
    """The message's JSON, validated as every receiver will validate it.

    msgspec writes NaN and ±inf as ``null`` and checks the ``Annotated`` bounds only when it
    decodes, so a Struct holding a NaN, an inf or an absurd magnitude encodes without a word.
    The payload is therefore decoded once with the type's own validating decoder (the one
    receivers use) before it leaves: a message that is published is one that every receiver
    accepts. That costs one decode per message (benchmarks/bench_encode.py: ~1-3 µs each,
    a few per cent of a tick); the alternatives measured were slower or checked less.
    Raises :class:`EncodeError` naming the type and the field path.
    """
    payload = _ENCODER.encode(msg)
    try:
        decoder(type(msg)).decode(payload)
    except msgspec.ValidationError as err:
        raise EncodeError(_refusal(type(msg), str(err))) from None
    return payload


def _refusal(kind: type[m.Struct], reason: str) -> str:
    """``LidarScan `$.ranges_m[3]`: not a finite number (NaN or inf)`` from msgspec's words.

    No field of a message is optional, so the only way a ``null`` gets into the JSON is a
    float that is NaN or infinite.
    """
    what, _, path = reason.partition(" - at ")
    if what.endswith("got `null`"):
        what = "not a finite number (NaN or inf)"
    return f"refusing to encode {kind.__name__} {path or '`$`'}: {what}"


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


@cache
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
    ("truth", "disturbance"): m.Disturbance,
    ("agent", "*", "cmd"): m.WheelCommand,
    ("agent", "*", "state"): m.AgentState,
    ("agent", "*", "perception"): m.Perception,
    ("agent", "*", "role", "announce"): m.RoleAnnounce,
    ("agent", "*", "role", "bid"): m.RoleBid,
    ("agent", "*", "role", "award"): m.RoleAward,
    ("agent", "*", "role", "renewal"): m.RoleRenewal,
    ("events", "*"): m.Event,
    ("faults", "*"): m.Event,
}


def type_for_key(key: str) -> type[m.Message] | None:
    """The message type of a full key ``pushwatch/<run>/...``, or None if it is not ours."""
    chunks = key.split("/")
    if len(chunks) < 3 or chunks[0] != "pushwatch":
        return None
    return _type_for_chunks(tuple(chunks[2:]))


def type_for_topic(topic: str) -> type[m.Message] | None:
    """The message type of a recorded topic, in either form (``/sim/clock`` or an older file's
    ``pushwatch/<run>/sim/clock``, see :func:`bus_schemas.keys.relative_key`), or None."""
    rel = relative_key(topic)
    return None if rel is None else _type_for_chunks(tuple(rel.split("/")))


def _type_for_chunks(rest: tuple[str, ...]) -> type[m.Message] | None:
    if len(rest) > 2 and rest[0] == TEAM_ROOT:  # a team's key: its layout under team/<name>/
        rest = rest[2:]
    for pattern, kind in _BY_SUFFIX.items():
        if len(pattern) == len(rest) and all(
            p in ("*", c) for p, c in zip(pattern, rest, strict=True)
        ):
            return kind
    return None


def key_schema(key: str) -> tuple[str, bytes] | None:
    """The schema name and JSON Schema (bytes) of what travels on a full key, or None if the key
    is not one of ours: what a recording's channel and a live view's channel carry."""
    kind = type_for_key(key)
    return None if kind is None else (schema_name(kind), json_schema_bytes(kind))


def type_by_schema_name(name: str) -> type[m.Message] | None:
    for kind in m.MESSAGE_TYPES:
        if schema_name(kind) == name:
            return kind
    return None
