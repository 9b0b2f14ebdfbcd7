"""No NaN, inf or out-of-bound number leaves a publisher: ``codec.encode`` refuses it.

msgspec writes NaN and ±inf as ``null`` and checks bounds only on decode; before encode
validated, a simulator whose box pose became NaN published ``null`` on ``truth/state``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import msgspec
import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from tests.bus.test_schemas import SAMPLES

Path = tuple[str | int, ...]  # field names and list indices from the message down
NOT_FINITE = (math.nan, math.inf, -math.inf)


def numeric_paths(value: Any, path: Path = ()) -> Iterator[Path]:
    """Every int and float leaf of a message (the first element of each list)."""
    if isinstance(value, msgspec.Struct):
        for field in value.__struct_fields__:
            yield from numeric_paths(getattr(value, field), (*path, field))
    elif isinstance(value, list) and value:
        yield from numeric_paths(value[0], (*path, 0))
    elif isinstance(value, int | float) and not isinstance(value, bool):
        yield path


def replaced(value: Any, path: Path, new: float) -> Any:
    """``value`` with the leaf at ``path`` replaced by ``new`` (Structs are frozen: copies)."""
    if not path:
        return new
    head, rest = path[0], path[1:]
    if isinstance(head, int):
        items = list(value)
        items[head] = replaced(items[head], rest, new)
        return items
    return msgspec.structs.replace(value, **{head: replaced(getattr(value, head), rest, new)})


def json_path(path: Path) -> str:
    return "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path)


CASES = [
    pytest.param(sample, path, value, id=f"{type(sample).__name__}{json_path(path)}={value}")
    for sample in SAMPLES
    for path in numeric_paths(sample)
    for value in NOT_FINITE
]


def test_every_message_type_has_numbers_to_poke() -> None:
    assert {type(sample) for sample, *_ in (case.values for case in CASES)} == set(m.MESSAGE_TYPES)


@pytest.mark.parametrize(("sample", "path", "value"), CASES)
def test_a_non_finite_number_is_refused_at_encode(
    sample: m.Message, path: Path, value: float
) -> None:
    bad = replaced(sample, path, value)
    with pytest.raises(ValueError) as caught:  # codec.EncodeError
        codec.encode(bad)
    message = str(caught.value)
    assert type(sample).__name__ in message
    assert f"`{json_path(path)}`" in message
    assert "not a finite number" in message


@pytest.mark.parametrize(
    ("msg", "field"),
    [
        (
            m.RobotPose(
                header=SAMPLES[1].header,
                robot="watcher",
                pose=m.Pose2(x_m=2e6, y_m=0.0, theta_rad=0.0),
            ),
            "$.pose.x_m",
        ),
        (m.Event(header=SAMPLES[1].header, kind="two words", source="sim", detail=""), "$.kind"),
        (
            m.LidarScan(
                header=SAMPLES[1].header,
                robot="watcher",
                angle_min_rad=0.0,
                angle_increment_rad=0.1,
                range_max_m=5.0,
                ranges_m=[1.0, -0.5],
            ),
            "$.ranges_m[1]",
        ),
    ],
)
def test_an_out_of_bound_field_is_refused_at_encode(msg: m.Message, field: str) -> None:
    with pytest.raises(codec.EncodeError) as caught:
        codec.encode(msg)
    assert f"{type(msg).__name__} `{field}`: Expected" in str(caught.value)


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda s: type(s).__name__)
def test_validation_does_not_change_the_bytes(msg: m.Message) -> None:
    assert codec.encode(msg) == msgspec.json.encode(msg)
