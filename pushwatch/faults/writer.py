"""A fault plan back to TOML (the standard library reads TOML but does not write it).

Only what a plan holds is supported: strings, numbers, booleans, lists and nested tables, with
unset (None) fields left out. ``loads(dumps(plan)) == plan`` for every valid plan.
"""

from __future__ import annotations

import json
import math
from typing import Any

import msgspec

from pushwatch.faults.plan import FaultPlan


def dumps(plan: FaultPlan, *, comment: str = "") -> str:
    data: dict[str, Any] = msgspec.to_builtins(plan)
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    rules = data.pop("rule")
    lines += [f"{k} = {toml_value(v)}" for k, v in data.items() if v is not None]
    for rule in rules:
        lines += ["", "[[rule]]"]
        lines += [f"{k} = {toml_value(v)}" for k, v in rule.items() if v is not None]
    return "\n".join(lines) + "\n"


def dumps_tables(data: dict[str, Any], *, comment: str = "") -> str:
    """Any table of plain values (e.g. ``msgspec.to_builtins`` of a scenario) as TOML: one
    ``key = value`` line per top-level key, nested tables inline, None fields left out."""
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    lines += [f"{k} = {toml_value(v)}" for k, v in data.items() if v is not None]
    return "\n".join(lines) + "\n"


def toml_value(v: Any) -> str:
    """One TOML value (an inline table for a dict); also for other files written as TOML."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        items = ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items() if x is not None)
        return "{ " + items + " }" if items else "{}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")
