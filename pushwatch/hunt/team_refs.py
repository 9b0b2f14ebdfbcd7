"""A space names robots by their place in the team, so one space fits every scenario. Pure.

Wherever a space names processes (``processes``, ``receivers``) or keys, it may write, besides
sim, recorder and a robot's id, a *team reference* that each hunt resolves against its
scenario's team, by the roles the robots *start* in (bus_schemas/team.py):

* ``@watcher``: the robot that starts as the watcher;
* ``@pushers``: every robot that starts as a pusher, pusher_1 … pusher_k (from the left);
* ``@pusher_<i>``: the one that starts as pusher i;
* ``@spares``: every robot that starts as a spare, in the scenario's order;
* ``@robots``: every robot of the team, in the scenario's order.

In a list, a reference stands for its robots in that order (a name met twice counts once): for
``paper_static`` ``["@watcher", "@pushers", "@spares"]`` is ``["watcher", "pusher_l",
"pusher_r"]``, the very list the spaces named before, so its hunts draw the same cases. In a
key a reference is one chunk (``agent/@watcher/perception``); a key with a reference to several
robots stands for one key per robot, in order. The plan a case is drawn into names robots by
id, as every plan does: who holds a role *later* (an auction) is not the plan's to follow.

A list that resolves to nobody, or a literal name that is not a process of the scenario's run,
is a :class:`~pushwatch.hunt.space.SpaceError` naming the field, before any case is drawn.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator, Sequence
from typing import TypeVar

import msgspec

from bus_schemas.roles import SPARE, WATCHER_ROLE, pusher_index, pusher_role
from bus_schemas.scenario import Scenario
from bus_schemas.team import formation_team, initial_holder, robot_ids
from pushwatch.faults.plan import NOT_AGENTS

REF_PATTERN = r"@(watcher|pushers|spares|robots|pusher_[1-9][0-9]*)"
_REF = re.compile(rf"^{REF_PATTERN}$")
REFS_IN_WORDS = "@watcher, @pushers, @pusher_<i>, @spares, @robots"
S = TypeVar("S", bound=msgspec.Struct)


class UnresolvedError(ValueError):
    """A space's names do not fit the scenario's team: (field path, what is wrong)."""

    def __init__(self, at: str, what: str) -> None:
        super().__init__(f"`{at}` {what}")
        self.at, self.what = at, what


def is_ref(name: str) -> bool:
    return _REF.match(name) is not None


def members(ref: str, scenario: Scenario) -> tuple[str, ...]:
    """The robots a team reference stands for in ``scenario`` (module docstring)."""
    team = scenario.team
    what = ref[1:]
    if what == "robots":
        return robot_ids(team)
    if what == "spares":
        return tuple(robot.id for robot in team if robot.role == SPARE)
    if what == "pushers":
        try:
            return formation_team(team)
        except ValueError:
            return ()
    role = WATCHER_ROLE if what == WATCHER_ROLE else pusher_role(pusher_index(what) or 0)
    holder = initial_holder(team, role)
    return () if holder is None else (holder,)


def resolve_names(names: Sequence[str], scenario: Scenario, at: str) -> list[str]:
    """``names`` with each reference replaced by its robots, each name once, in order; every
    literal one a process of the scenario's run."""
    known = set(robot_ids(scenario.team)) | set(NOT_AGENTS)
    out: list[str] = []
    for j, name in enumerate(names):
        if is_ref(name):
            found = members(name, scenario)
        elif name in known:
            found = (name,)
        else:
            raise UnresolvedError(
                f"{at}[{j}]",
                f"({name!r}) is no process of scenario {scenario.name}: expected sim, recorder, "
                f"a robot of its team ({', '.join(robot_ids(scenario.team))}) or {REFS_IN_WORDS}",
            )
        out += [robot for robot in found if robot not in out]
    if not out:
        raise UnresolvedError(at, f"names nobody of scenario {scenario.name}'s team")
    return out


def resolve_keys(keys: Sequence[str], scenario: Scenario, at: str) -> list[str]:
    """``keys`` with each reference chunk replaced by its robots (several: one key each)."""
    out: list[str] = []
    for key in keys:
        chunks = key.split("/")
        options = [members(c, scenario) if is_ref(c) else (c,) for c in chunks]
        out += ["/".join(combo) for combo in itertools.product(*options)]
    if not out:
        raise UnresolvedError(at, f"names no key of scenario {scenario.name}'s team")
    return out


def resolved(value: S, scenario: Scenario, at: str = "$") -> S:
    """``value`` (a space, or any table of one) with every team reference resolved."""
    changes = dict(_changes(value, scenario, at))
    return msgspec.structs.replace(value, **changes) if changes else value


def _changes(value: msgspec.Struct, scenario: Scenario, at: str) -> Iterator[tuple[str, object]]:
    for name in value.__struct_fields__:
        field = getattr(value, name)
        where = f"{at}.{name}"
        if isinstance(field, msgspec.Struct):
            new = resolved(field, scenario, where)
            if new is not field:
                yield name, new
        elif name == "keys":
            yield name, resolve_keys(field, scenario, where)
        elif name in ("processes", "receivers") and field is not None:
            yield name, resolve_names(field, scenario, where)
