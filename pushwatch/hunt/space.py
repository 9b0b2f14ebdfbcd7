"""A hunt's space: which faults (and worlds) a case may be drawn from, and what it must survive.

TOML decoded into frozen Structs with unknown fields forbidden, through the one loader
(bus_schemas/files.py): a bad file is one line naming the file, the field path and what was
expected. Shipped spaces live in ``pushwatch/hunt/spaces/*.toml`` (package data) and are
addressed by name like scenarios and fault plans. The format: ``pushwatch/hunt/README.md``.

A range is ``[low, high]`` (``low <= high``); a draw is uniform in it (whole numbers for
counts and ticks).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Literal, get_args

import msgspec
from msgspec import Meta

from bus_schemas.files import ConfigError, ShippedFiles
from bus_schemas.scenario import Scenario
from pushwatch.faults.plan import KeyExpr, explain_names, key_problem
from pushwatch.hunt.team_refs import REF_PATTERN, REFS_IN_WORDS, UnresolvedError, is_ref, resolved

Probability = Annotated[float, Meta(ge=0.0, le=1.0)]
Seconds = Annotated[float, Meta(ge=0.0, le=86400.0)]
PositiveSeconds = Annotated[float, Meta(gt=0.0, le=86400.0)]
Ticks = Annotated[int, Meta(ge=0, le=1000)]
Metres = Annotated[float, Meta(ge=0.0, le=1000.0)]
Coordinate = Annotated[float, Meta(ge=-1000.0, le=1000.0)]
Count = Annotated[int, Meta(ge=0, le=16)]
Radians = Annotated[float, Meta(ge=0.0, le=math.pi)]
Speed = Annotated[float, Meta(ge=0.0, le=10.0)]
ProbabilityRange = tuple[Probability, Probability]
SecondsRange = tuple[Seconds, Seconds]
PositiveSecondsRange = tuple[PositiveSeconds, PositiveSeconds]
TicksRange = tuple[Ticks, Ticks]
MetresRange = tuple[Metres, Metres]
CountRange = tuple[Count, Count]
Keys = Annotated[list[KeyExpr], Meta(min_length=1)]
# A process as a plan names it, or a team reference (team_refs.py) that each hunt resolves
# against its scenario's team; an agent the same, but never the simulator or the recorder.
_PROCESS = rf"^({REF_PATTERN}|[A-Za-z0-9_.-]+)$"
_AGENT = rf"^({REF_PATTERN}|(?!(sim|recorder|launcher|view)$)[A-Za-z0-9_.-]+)$"
SpaceProcess = Annotated[str, Meta(min_length=1, max_length=64, pattern=_PROCESS)]
SpaceAgent = Annotated[str, Meta(min_length=1, max_length=64, pattern=_AGENT)]
Receivers = Annotated[list[SpaceProcess], Meta(min_length=1)]
Agents = Annotated[list[SpaceAgent], Meta(min_length=1)]
_NAMES_EXPECTED = {
    f"Expected `str` matching regex {_AGENT!r}": (
        f"Expected a robot's id or one of {REFS_IN_WORDS} (only agents are killed or frozen: "
        "not sim, recorder, launcher or view)"
    ),
    f"Expected `str` matching regex {_PROCESS!r}": (
        f"Expected sim, recorder, a robot's id (letters, digits, '_', '.', '-') or one of "
        f"{REFS_IN_WORDS}"
    ),
}

Kind = Literal["drop", "burst", "delay", "duplicate", "reorder", "partition", "kill", "freeze"]
KINDS: tuple[Kind, ...] = get_args(Kind)


class Spec(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Base of every space table."""


class Windows(Spec, frozen=True, kw_only=True):
    """When a message fault acts: ``count`` windows, each ``length_s`` long, starting in
    ``start_s``; with ``forever`` probability instead the whole run (no window)."""

    count: CountRange = (1, 1)
    start_s: SecondsRange = (0.0, 40.0)
    length_s: PositiveSecondsRange = (1.0, 10.0)
    forever: Probability = 0.0


class Targets(Spec, frozen=True, kw_only=True):
    """Where a message fault acts: one key expression drawn from ``keys``; receivers a
    non-empty subset of ``receivers`` (unset: the plan's default, every process but the
    recorder)."""

    keys: Keys
    receivers: Receivers | None = None


class DropKind(Targets, frozen=True, kw_only=True):
    weight: Annotated[float, Meta(ge=0.0)] = 1.0
    probability: ProbabilityRange
    windows: Windows = Windows()


class BurstKind(Targets, frozen=True, kw_only=True):
    """Gilbert-Elliott bursts (loss 0 in the good state, 1 in the bad)."""

    weight: Annotated[float, Meta(ge=0.0)] = 1.0
    p_good_to_bad: ProbabilityRange
    p_bad_to_good: ProbabilityRange
    windows: Windows = Windows()


class DelayKind(Targets, frozen=True, kw_only=True):
    """Lockstep ticks ± jitter (the jitter is clipped to the drawn delay)."""

    weight: Annotated[float, Meta(ge=0.0)] = 1.0
    ticks: TicksRange
    jitter_ticks: TicksRange = (0, 0)
    windows: Windows = Windows()


class DuplicateKind(Targets, frozen=True, kw_only=True):
    weight: Annotated[float, Meta(ge=0.0)] = 1.0
    probability: ProbabilityRange
    windows: Windows = Windows()


class ReorderKind(Targets, frozen=True, kw_only=True):
    weight: Annotated[float, Meta(ge=0.0)] = 1.0
    probability: ProbabilityRange
    max_hold_ticks: Annotated[int, Meta(ge=1, le=1000)] = 10
    windows: Windows = Windows()


class PartitionKind(Spec, frozen=True, kw_only=True):
    """One process cut off from every other (but the recorder) for a window."""

    weight: Annotated[float, Meta(ge=0.0)] = 1.0
    processes: Receivers
    windows: Windows = Windows()


class KillKind(Spec, frozen=True, kw_only=True):
    """An agent killed at ``at_s`` and started again ``restart_after_s`` later; with
    ``for_good`` probability never started again."""

    weight: Annotated[float, Meta(ge=0.0)] = 1.0
    processes: Agents
    at_s: SecondsRange
    restart_after_s: PositiveSecondsRange
    for_good: Probability = 0.0


class FreezeKind(Spec, frozen=True, kw_only=True):
    weight: Annotated[float, Meta(ge=0.0)] = 1.0
    processes: Agents
    at_s: SecondsRange
    for_s: PositiveSecondsRange


class Faults(Spec, frozen=True, kw_only=True):
    """How many faults a case has (``count``), and each kind that may be drawn (by weight)."""

    count: CountRange = (1, 3)
    drop: DropKind | None = None
    burst: BurstKind | None = None
    delay: DelayKind | None = None
    duplicate: DuplicateKind | None = None
    reorder: ReorderKind | None = None
    partition: PartitionKind | None = None
    kill: KillKind | None = None
    freeze: FreezeKind | None = None

    def kinds(self) -> list[tuple[Kind, float]]:
        """The kinds this space draws, with their weights, in KINDS order."""
        found: list[tuple[Kind, float]] = []
        for kind in KINDS:
            weight: float = getattr(getattr(self, kind), "weight", 0.0)
            if weight > 0:
                found.append((kind, weight))
        return found


class Noise(Spec, frozen=True, kw_only=True):
    range_sigma_m: MetresRange = (0.0, 0.0)
    bearing_sigma_rad: tuple[Radians, Radians] = (0.0, 0.0)
    pose_sigma_m: MetresRange = (0.0, 0.0)
    pose_sigma_rad: tuple[Radians, Radians] = (0.0, 0.0)


class Worlds(Spec, frozen=True, kw_only=True):
    """Worlds drawn around the scenario's box and robots (see draw.py for the construction).

    The truck stands ``truck_distance_m`` from the box at ``truck_bearing_rad`` from the box's
    heading, moving at ``truck_speed_mps`` across the route. Obstacles stand on the straight
    route: the first ``first_obstacle_m`` from the box, then ``spacing_m`` apart, each of sides
    ``obstacle_size_m``, its centre ``offset_m`` to the side of the route; ``gates`` of them
    are pairs, one each side, ``gap_width_m`` apart. None stands within
    ``truck_clearance_m`` of the truck.
    """

    obstacles: CountRange = (0, 2)
    obstacle_size_m: MetresRange = (0.4, 1.0)
    first_obstacle_m: MetresRange = (4.0, 6.0)
    spacing_m: MetresRange = (8.0, 10.0)
    offset_m: tuple[Coordinate, Coordinate] = (-0.5, 0.5)
    gates: CountRange = (0, 0)
    gap_width_m: MetresRange = (4.0, 5.0)
    truck_distance_m: MetresRange = (12.0, 18.0)
    truck_bearing_rad: tuple[Coordinate, Coordinate] = (-1.2, 1.2)
    truck_speed_mps: tuple[Speed, Speed] = (0.0, 0.0)
    truck_clearance_m: Metres = 4.0
    noise: Noise = Noise()


class Invariants(Spec, frozen=True, kw_only=True):
    """What every run of the space must satisfy (see invariants.py for each one)."""

    # Liveness: the box delivered within the scenario's time limit (a survivable space).
    delivered: bool = True
    max_drive_without_box_m: Metres = 1.0
    min_box_clearance_m: Metres = 0.0
    # The formation held: the run's mean deviation |d − d0| at most this (None: not checked).
    max_mean_deviation_m: Metres | None = None


class Space(Spec, frozen=True, kw_only=True):
    description: str = ""
    faults: Faults = Faults()
    worlds: Worlds | None = None
    invariants: Invariants = Invariants()


class SpaceError(ConfigError):
    """A space that cannot be used; the message is one line meant for the user."""


SHIPPED = ShippedFiles("pushwatch.hunt", "spaces", "space", SpaceError)


def builtin_names() -> list[str]:
    return SHIPPED.names()


def load(name_or_path: str | Path) -> Space:
    raw, source = SHIPPED.read(str(name_or_path))
    return loads(raw.decode("utf-8", errors="replace"), source)


def _explain(message: str) -> str:
    for regex, words in _NAMES_EXPECTED.items():
        message = message.replace(regex, words)
    return explain_names(message)


def loads(text: str, source: str = "<space>") -> Space:
    space = SHIPPED.decode(text.encode(), source, Space, _explain)
    problem = next(_problems(space), None)
    if problem is not None:
        field, what = problem
        raise SpaceError(f"{source}: `{field}` {what}")
    return space


def for_scenario(space: Space, scenario: Scenario, source: str) -> Space:
    """``space`` with its team references resolved against ``scenario``'s team
    (team_refs.py); SpaceError, one line naming the field, where they do not fit it."""
    try:
        return resolved(space, scenario)
    except UnresolvedError as err:
        raise SpaceError(f"{source}: {err}") from None


# ---- checks that span fields

Problem = tuple[str, str]


def _problems(space: Space) -> Iterator[Problem]:
    yield from _ranges(space, "$")
    f = space.faults
    if not f.kinds() and f.count[1] > 0:
        yield "$.faults", "names no fault kind with weight > 0 (drop, burst, delay, ...)"
    for kind in ("drop", "burst", "delay", "duplicate", "reorder"):
        table = getattr(f, kind)
        for j, expr in enumerate(table.keys if table is not None else ()):
            what = key_problem(_as_key(expr))
            if what is not None:
                yield f"$.faults.{kind}.keys[{j}]", what
    if space.worlds is not None and space.worlds.gates[1] > space.worlds.obstacles[1]:
        yield "$.worlds.gates", "must not exceed the obstacles' count (a gate is an obstacle pair)"


def _as_key(expr: str) -> str:
    """A key expression with each team reference chunk as a robot's id would stand."""
    return "/".join("robot" if is_ref(chunk) else chunk for chunk in expr.split("/"))


def _ranges(value: object, at: str) -> Iterator[Problem]:
    """Every ``[low, high]`` pair with low <= high, anywhere in the space."""
    if isinstance(value, msgspec.Struct):
        for name in value.__struct_fields__:
            yield from _ranges(getattr(value, name), f"{at}.{name}")
    elif isinstance(value, tuple):
        if len(value) != 2:
            yield at, f"must be a range [low, high], got {len(value)} values"
        elif value[0] > value[1]:
            yield at, f"is a range [low, high]: low ({value[0]}) must not exceed high ({value[1]})"
