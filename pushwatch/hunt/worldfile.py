"""A scenario written back as TOML: a drawn world becomes a file `pushwatch run` takes."""

from __future__ import annotations

from typing import Any

import msgspec

from bus_schemas.scenario import Scenario
from pushwatch.faults.writer import toml_value


def scenario_toml(scenario: Scenario, *, comment: str = "") -> str:
    """TOML that ``bus_schemas.scenario.loads`` reads back as ``scenario``."""
    data: dict[str, Any] = msgspec.to_builtins(scenario)
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    lines += _table(data, "")
    return "\n".join(lines).strip("\n") + "\n"


def _is_tables(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _table(data: dict[str, Any], prefix: str) -> list[str]:
    lines = [
        f"{k} = {toml_value(v)}"
        for k, v in data.items()
        if v is not None and not isinstance(v, dict) and not _is_tables(v)
    ]
    for key, value in data.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            lines += ["", f"[{path}]", *_table(value, f"{path}.")]
        elif _is_tables(value):
            for item in value:
                lines += ["", f"[[{path}]]", *_table(item, f"{path}.")]
    return lines
