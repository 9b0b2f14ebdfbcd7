"""Valid and hostile payloads for every message type, generated from the contract itself.

Valid messages are built from ``msgspec.inspect`` of each type (so a field added to
bus_schemas is covered without touching this file; a *kind* of field this generator does not
know fails loudly). Hostile payloads are mutations of valid ones: structural (wrong types,
out-of-range, NaN/inf literals, huge numbers and arrays, deep nesting, unicode junk, missing and
unknown fields) and byte-level (truncation, bit flips, splices, invalid UTF-8, random bytes).
Everything is drawn from the ``random.Random`` passed in, so a seed fixes the whole corpus.
"""

from __future__ import annotations

import math
import random
import re
from collections.abc import Callable, Iterator
from functools import cache
from typing import Any

import msgspec
import msgspec.inspect as mi

from bus_schemas import messages as m
from bus_schemas.roles import ROLE_PATTERN, SPARE, WATCHER_ROLE

NAME_CHARS = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-"
NAME_PATTERN = "^[A-Za-z0-9_.-]+$"
UNICODE_JUNK = (
    "\u0000", "\u0007", "\u202e", "\ufeff", "\uffff", "\U0010ffff", "e\u0301" * 50,
    "\U0001f916", "𝕡𝕦𝕤𝕙", "日本語", "\\", '"', "\n\r\t", "%s%n", "../../etc/passwd",
    "' OR 1=1 --", "a" * 70, "",
)  # fmt: skip
# Raw JSON texts put where a value belongs: not all of them are JSON at all.
RAW_LITERALS = (
    "NaN", "-NaN", "Infinity", "-Infinity", "inf", "nan", "1e999", "-1e999", "1e-999",
    "18446744073709551616", "-9223372036854775809", "1" + "0" * 400, "-0", "0.0", "-0.0",
    "1.7976931348623157e308", "5e-324", "0x10", "+1", ".5", "01", "1_000", "1e", "--1",
    "true", "false", "null", "tru", "nul", "[]", "{}", '""', '"\\ud800"', '"\\udc00\\ud800"',
    '"\\u0000"', '"\\x41"', "undefined", "'single'", "[1,]", '{"a":1,}', "[" * 64 + "]" * 64,
)  # fmt: skip
INVALID_UTF8 = (b"\xff", b"\xc0\x80", b"\xed\xa0\x80", b"\xf4\x90\x80\x80", b"\xe2\x82", b"\x80")

HOLE = "\u0000HOLE\u0000"  # replaced by a raw literal after encoding
_HOLE_BYTES = msgspec.json.encode(HOLE)

Json = Any  # a JSON-shaped Python value


# ---- valid values


def valid_value(t: mi.Type, rng: random.Random) -> Json:
    """A random JSON value that ``t`` accepts."""
    if isinstance(t, mi.StructType):
        if t.array_like:  # on the wire an array of its fields (CoverageRun)
            return [valid_value(f.type, rng) for f in t.fields]
        return {f.encode_name: valid_value(f.type, rng) for f in t.fields}
    if isinstance(t, mi.BoolType):
        return rng.random() < 0.5
    if isinstance(t, mi.IntType):
        lo = t.ge if t.ge is not None else (t.gt + 1 if t.gt is not None else -(2**31))
        hi = t.le if t.le is not None else (t.lt - 1 if t.lt is not None else 2**31)
        edge = rng.random()
        if edge < 0.1:
            return lo
        if edge < 0.2 and t.le is not None:
            return hi
        return rng.randint(lo, min(hi, lo + 100_000))
    if isinstance(t, mi.FloatType):
        # An exclusive bound (gt, lt: Coverage.cell_m > 0) is met by the next float inside it.
        low = (
            float(t.ge)
            if t.ge is not None
            else (math.nextafter(float(t.gt), math.inf) if t.gt is not None else -1e6)
        )
        high = (
            float(t.le)
            if t.le is not None
            else (math.nextafter(float(t.lt), -math.inf) if t.lt is not None else 1e6)
        )
        edge = rng.random()
        if edge < 0.05:
            return low
        if edge < 0.1:
            return high
        if edge < 0.2:
            specials = [v for v in (0.0, -0.0, 5e-324, 1e-300) if low <= v <= high]
            return rng.choice(specials) if specials else low
        return rng.uniform(low, high)
    if isinstance(t, mi.StrType):
        return _valid_str(t, rng)
    if isinstance(t, mi.LiteralType):
        return rng.choice(t.values)
    if isinstance(t, mi.ListType | mi.VarTupleType):  # both a JSON array
        cap = t.max_length if t.max_length is not None else 64
        low = t.min_length or 0
        n = cap if rng.random() < 0.002 else rng.randint(low, min(cap, low + 6))
        return [valid_value(t.item_type, rng) for _ in range(n)]
    if isinstance(t, mi.NoneType):
        return None
    if isinstance(t, mi.UnionType):  # e.g. an optional figure: either member, null included
        return valid_value(rng.choice(t.types), rng)
    raise NotImplementedError(f"payloads.py cannot generate {t!r}: extend valid_value()")


def _valid_str(t: mi.StrType, rng: random.Random) -> str:
    low = max(t.min_length or 0, 0)
    high = t.max_length if t.max_length is not None else 200
    n = rng.randint(low, min(high, max(low, 12)))
    if t.pattern is None:
        pool = [*"abc xyz", *UNICODE_JUNK[:10], "\U0001f916"]
        text = "".join(rng.choice(pool) for _ in range(n))
        return text[:high] if len(text) >= low else text + "a" * (low - len(text))
    if t.pattern == NAME_PATTERN:
        return "".join(rng.choice(NAME_CHARS) for _ in range(max(n, 1)))
    if t.pattern == ROLE_PATTERN:
        return rng.choice([WATCHER_ROLE, SPARE, f"pusher_{rng.randint(1, 99)}"])
    raise NotImplementedError(f"payloads.py knows no strings for pattern {t.pattern!r}")


@cache
def type_info(kind: type[m.Struct]) -> mi.Type:
    return mi.type_info(kind)


def valid_message(kind: type[m.Message], rng: random.Random) -> Json:
    return valid_value(type_info(kind), rng)


def encode(value: Json) -> bytes:
    return msgspec.json.encode(value)


# ---- checking a decoded message independently of msgspec's own validation


def violations(value: Any, t: mi.Type, path: str = "$") -> Iterator[str]:
    """Where a decoded value breaks its declared constraints (it should be nowhere)."""
    if isinstance(t, mi.StructType):
        if not isinstance(value, t.cls):
            yield f"{path}: {type(value).__name__} is not {t.cls.__name__}"
            return
        for f in t.fields:
            yield from violations(getattr(value, f.name), f.type, f"{path}.{f.name}")
    elif isinstance(t, mi.BoolType):
        if not isinstance(value, bool):
            yield f"{path}: not a bool"
    elif isinstance(t, mi.IntType):
        if not isinstance(value, int) or isinstance(value, bool):
            yield f"{path}: {value!r} is not an int"
        else:
            yield from _bounds(value, t, path)
    elif isinstance(t, mi.FloatType):
        if not isinstance(value, float) or not math.isfinite(value):
            yield f"{path}: {value!r} is not a finite float"
        else:
            yield from _bounds(value, t, path)
    elif isinstance(t, mi.StrType):
        if not isinstance(value, str):
            yield f"{path}: not a str"
            return
        if t.min_length is not None and len(value) < t.min_length:
            yield f"{path}: shorter than {t.min_length}"
        if t.max_length is not None and len(value) > t.max_length:
            yield f"{path}: longer than {t.max_length}"
        if t.pattern is not None and not re.search(t.pattern, value):
            yield f"{path}: {value!r} does not match {t.pattern}"
        if any(0xD800 <= ord(c) <= 0xDFFF for c in value):
            yield f"{path}: lone surrogate in {value!r}"
    elif isinstance(t, mi.LiteralType):
        if value not in t.values:
            yield f"{path}: {value!r} not in {t.values}"
    elif isinstance(t, mi.ListType | mi.VarTupleType):
        kind = list if isinstance(t, mi.ListType) else tuple
        if not isinstance(value, kind):
            yield f"{path}: not a {kind.__name__}"
            return
        if t.max_length is not None and len(value) > t.max_length:
            yield f"{path}: {len(value)} items, more than {t.max_length}"
        if t.min_length is not None and len(value) < t.min_length:
            yield f"{path}: fewer than {t.min_length} items"
        for i, item in enumerate(value):
            yield from violations(item, t.item_type, f"{path}[{i}]")
    elif isinstance(t, mi.NoneType):
        if value is not None:
            yield f"{path}: {value!r} is not None"
    elif isinstance(t, mi.UnionType):  # fine if it is fine as any one member
        each = [list(violations(value, member, path)) for member in t.types]
        if all(each):
            yield from min(each, key=len)
    else:
        yield f"{path}: unknown type {t!r}"


def _bounds(value: float, t: mi.IntType | mi.FloatType, path: str) -> Iterator[str]:
    if t.ge is not None and not value >= t.ge:
        yield f"{path}: {value!r} < {t.ge}"
    if t.gt is not None and not value > t.gt:
        yield f"{path}: {value!r} <= {t.gt}"
    if t.le is not None and not value <= t.le:
        yield f"{path}: {value!r} > {t.le}"
    if t.lt is not None and not value < t.lt:
        yield f"{path}: {value!r} >= {t.lt}"


# ---- structural mutations (on the JSON value, before encoding)


def _slots(value: Json, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Places in a JSON value (dict keys, the first list items), depth first, 8 levels at most."""
    yield path
    if len(path) >= 8:
        return
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _slots(v, (*path, k))
    elif isinstance(value, list) and len(value) <= 64:  # a huge array is one leaf: its items
        for i, v in enumerate(value[:8]):  # are one shared object, never mutated
            yield from _slots(v, (*path, i))


def _get(value: Json, path: tuple[Any, ...]) -> Json:
    for step in path:
        value = value[step]
    return value


def _set(value: Json, path: tuple[Any, ...], new: Json) -> Json:
    if not path:
        return new
    _get(value, path[:-1])[path[-1]] = new
    return value


def _deep(rng: random.Random) -> Json:
    depth = rng.choice([2, 10, 100, 600])
    inner: Json = rng.choice([1, "x", None, {}, HOLE])
    for _ in range(depth):
        inner = [inner] if rng.random() < 0.5 else {"k": inner}
    return inner


def hostile_value(rng: random.Random, near: Json) -> Json:
    """A JSON value of the wrong type, out of range, huge, deep, or of junk text."""
    if rng.random() < 0.03:  # big ones are rare: they cost time to make, not to reject
        if rng.random() < 0.5:
            item = rng.choice([0.0, 1.0, {"x_m": 0.0, "y_m": 0.0}, "a", None])
            return [item] * rng.choice([4097, 20001, 50_000])  # over every max_length
        return rng.choice(UNICODE_JUNK) * rng.choice([100, 5000])
    kind = rng.randrange(11)
    if kind == 0:
        return rng.choice([None, True, False, "", "1", "0.5", [], {}, [1, 2], {"x": 1}])
    if kind == 1:  # valid-looking numbers out of any range the contract allows
        return rng.choice(
            [-1, -1e-9, 2**63, 2**64, -(2**63) - 1, 10**30, 1e7, -1e7, 1e308, -1e308, 1001.0]
        )
    if kind == 2 and isinstance(near, (int, float)) and not isinstance(near, bool):
        scaled = near * rng.choice([-1, 10, 1e6, 1e300]) + rng.choice([0, 1, -1])
        return scaled if math.isfinite(scaled) else HOLE
    if kind == 3:
        return rng.choice(UNICODE_JUNK) * rng.choice([1, 3, 30])
    if kind == 4:
        return _deep(rng)
    if kind == 5:
        return HOLE  # becomes a raw literal (NaN, 1e999, 0x10, ...)
    if kind == 6 and isinstance(near, float):
        return rng.choice([1e-320, -5e-324, 2.0**1023, -(2.0**1023), 1000.0000001, 1e6 + 1])
    if kind == 7 and isinstance(near, str):
        return near + rng.choice(UNICODE_JUNK)
    if kind == 8 and isinstance(near, list):
        return [*near, *[rng.choice([None, "x", -1, [], 1e9]) for _ in range(3)]]
    if kind == 9 and isinstance(near, dict):
        return {**near, rng.choice(["extra", "", "\u0000", "header"]): rng.choice([1, None, {}])}
    return rng.choice([float(rng.randint(-3, 3)), rng.randint(-(2**70), 2**70), "x" * 65])


def mutate_structure(msg: Json, rng: random.Random) -> Json:
    """One to three structural changes: wrong or hostile values, missing or unknown fields."""
    for _ in range(rng.choice([1, 1, 1, 2, 3])):
        path = rng.choice(list(_slots(msg)))
        target = _get(msg, path)
        op = rng.randrange(10)
        parent = _get(msg, path[:-1]) if path else None
        if op < 6 or not isinstance(parent, dict):
            msg = _set(msg, path, hostile_value(rng, target) if op < 9 else [target, target])
        elif op == 6:
            del parent[path[-1]]  # a missing field
        elif op == 7:
            parent[f"{path[-1]}_"] = target  # an unknown field
        else:
            parent[str(path[-1]).upper()] = parent.pop(path[-1])  # a misspelt field
    return msg


def encode_hostile(value: Json, rng: random.Random) -> bytes:
    """Encode, then put a raw literal (often not JSON at all) wherever a HOLE is."""
    data = msgspec.json.encode(value)
    while _HOLE_BYTES in data:
        data = data.replace(_HOLE_BYTES, rng.choice(RAW_LITERALS).encode(), 1)
    return data


# ---- byte-level mutations (on the encoded payload)


def mutate_bytes(data: bytes, rng: random.Random, other: bytes) -> bytes:
    buf = bytearray(data)
    op = rng.randrange(11)
    if op == 0 and buf:  # truncation
        return bytes(buf[: rng.randrange(len(buf))])
    if op == 1 and buf:  # bit flips
        for _ in range(rng.choice([1, 1, 2, 4, 8, 32])):
            i = rng.randrange(len(buf))
            buf[i] ^= 1 << rng.randrange(8)
        return bytes(buf)
    if op == 2 and buf:  # random byte overwrite, insert, delete
        for _ in range(rng.randint(1, 6)):
            i = rng.randrange(len(buf))
            choice = rng.randrange(3)
            if choice == 0:
                buf[i] = rng.randrange(256)
            elif choice == 1:
                buf.insert(i, rng.randrange(256))
            elif len(buf) > 1:
                del buf[i]
        return bytes(buf)
    if op == 3:  # splice with another message (often of another type)
        return bytes(buf[: rng.randrange(len(buf) + 1)] + other[rng.randrange(len(other) + 1) :])
    if op == 4 and buf:  # invalid UTF-8 inside the text
        i = rng.randrange(len(buf))
        return bytes(buf[:i] + rng.choice(INVALID_UTF8) + buf[i:])
    if op == 5 and buf:  # a chunk duplicated
        i = rng.randrange(len(buf))
        j = min(len(buf), i + rng.randint(1, 64))
        return bytes(buf[:j] + buf[i:j] * rng.randint(1, 50) + buf[j:])
    if op == 6:  # random bytes
        return rng.randbytes(rng.choice([0, 1, 2, 16, 256, 4096]))
    if op == 7:  # whitespace, BOM and garbage around a valid message
        pre = rng.choice([b"", b" ", b"\xef\xbb\xbf", b"\x00", b"\n\t"])
        post = rng.choice([b"", b" ", b"\x00", b"{}", b",", b"]", data])
        return pre + bytes(buf) + post
    if op == 8 and buf:  # structural characters swapped
        swaps = [(b"{", b"["), (b"}", b"]"), (b":", b","), (b'"', b"'"), (b",", b"")]
        a, b = rng.choice(swaps)
        return bytes(buf).replace(a, b, rng.randint(1, 3))
    if op == 9:  # a number token replaced by a raw literal
        text = bytes(buf)
        numbers = list(re.finditer(rb"-?\d+(\.\d+)?([eE][-+]?\d+)?", text))
        if numbers:
            hit = rng.choice(numbers)
            lit = rng.choice(RAW_LITERALS).encode()
            return text[: hit.start()] + lit + text[hit.end() :]
    # duplicated keys, or the whole payload repeated
    return bytes(buf) * rng.choice([2, 3]) if rng.random() < 0.5 else bytes(buf[::-1])


# ---- one stream of payloads for one message type


Payload = tuple[str, bytes]  # (how it was made, bytes)


def payloads(
    kind: type[m.Message], rng: random.Random, count: int, others: list[bytes]
) -> Iterator[Payload]:
    """``count`` payloads for ``kind``: about 10 % valid, the rest mutated in many ways."""
    makers: list[tuple[str, Callable[[], bytes]]] = []

    def valid() -> bytes:
        return encode(valid_message(kind, rng))

    def structural() -> bytes:
        return encode_hostile(mutate_structure(valid_message(kind, rng), rng), rng)

    def byte_level() -> bytes:
        return mutate_bytes(valid(), rng, rng.choice(others))

    def both() -> bytes:
        return mutate_bytes(structural(), rng, rng.choice(others))

    makers = [("valid", valid), ("structural", structural), ("bytes", byte_level), ("both", both)]
    weights = [1, 4, 4, 1]
    for _ in range(count):
        name, make = rng.choices(makers, weights)[0]
        yield name, make()
