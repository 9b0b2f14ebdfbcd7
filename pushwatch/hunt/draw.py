"""Drawing cases: (space, scenario, hunt seed, index) → a case. Pure and deterministic.

A case is a fault plan, the run's seed and, when the hunt draws worlds, the world (truck,
obstacles, noise) that replaces the scenario's. The space's team references (``@watcher``,
``@pushers``, ...: team_refs.py) are the scenario's robots by id in the plan.

Case ``i`` of hunt seed ``K`` comes from its own generator,
``random.Random("pushwatch-hunt:K:i")``: the same whatever was drawn before it, however many
runs the hunt has, and wherever it resumes (Python seeds a ``str`` through SHA-512, so neither
PYTHONHASHSEED nor the platform changes it).

Each drawn fault becomes one rule per window, named after its kind and number (``drop1``,
``drop1w2``, ...): the fault engine hashes rule names into its draws, so a rule that survives
shrinking makes the same decisions as before, whatever was removed around it.

Worlds are built so that they can be solved (the construction is in :func:`draw_world`);
every drawn world also passes the scenario checks (bus_schemas/scenario_checks.py), or it is
drawn again.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from typing import TypeVar

import msgspec

from bus_schemas.scenario import (
    NoiseSpec,
    ObstacleSpec,
    Scenario,
    ScenarioError,
    TruckSpec,
    checked,
)
from pushwatch.faults.plan import (
    AgentName,
    Delay,
    Drop,
    Duplicate,
    FaultPlan,
    Freeze,
    GilbertElliott,
    Kill,
    Partition,
    Reorder,
    Rule,
)
from pushwatch.hunt.space import Faults, Kind, Space, Targets, Windows, Worlds
from pushwatch.hunt.team_refs import resolved

T = TypeVar("T")
WORLD_ATTEMPTS = 50  # a drawn world that fails the scenario checks is drawn again


class DrawnWorld(msgspec.Struct, frozen=True, kw_only=True):
    """What a drawn world replaces in the scenario."""

    truck: TruckSpec
    obstacles: list[ObstacleSpec] = []
    noise: NoiseSpec = NoiseSpec()


class Case(msgspec.Struct, frozen=True, kw_only=True):
    """One run of a hunt: its plan, its seed and, if drawn, its world."""

    index: int
    seed: int
    plan: FaultPlan
    world: DrawnWorld | None = None


def rng_for(hunt_seed: int, index: int) -> random.Random:
    return random.Random(f"pushwatch-hunt:{hunt_seed}:{index}")


def draw_case(
    space: Space, base: Scenario, hunt_seed: int, index: int, *, worlds: bool = False
) -> Case:
    """Case ``index`` of the hunt with seed ``hunt_seed`` (see the module docstring)."""
    rng = rng_for(hunt_seed, index)
    seed = rng.randrange(2**31)
    plan = draw_plan(resolved(space.faults, base, "$.faults"), rng, index)
    world = None
    if worlds:
        if space.worlds is None:
            raise ValueError("the space has no [worlds] table to draw worlds from")
        world = draw_world(space.worlds, base, rng)
    return Case(index=index, seed=seed, plan=plan, world=world)


# ---- numbers


def uniform(rng: random.Random, span: tuple[float, float], digits: int = 3) -> float:
    low, high = span
    return round(rng.uniform(low, high), digits) if high > low else float(low)


def whole(rng: random.Random, span: tuple[int, int]) -> int:
    return rng.randint(span[0], span[1])


def subset(rng: random.Random, items: Sequence[T]) -> list[T]:
    """A non-empty subset, in the items' order."""
    chosen = [item for item in items if rng.random() < 0.5]
    return chosen or [rng.choice(list(items))]


# ---- fault plans


def draw_plan(faults: Faults, rng: random.Random, index: int) -> FaultPlan:
    kinds = faults.kinds()
    rules: list[Rule] = []
    busy: dict[str, list[tuple[float, float]]] = {}  # process faults' spans, per agent
    for number in range(1, whole(rng, faults.count) + 1 if kinds else 1):
        kind = rng.choices([k for k, _ in kinds], weights=[w for _, w in kinds])[0]
        rules += draw_fault(faults, kind, f"{kind}{number}", rng, busy)
    return FaultPlan(description=f"pushwatch hunt case {index}", rules=rules)


def draw_fault(
    faults: Faults,
    kind: Kind,
    name: str,
    rng: random.Random,
    busy: dict[str, list[tuple[float, float]]],
) -> list[Rule]:
    if kind == "kill":
        k = faults.kill
        assert k is not None
        at = uniform(rng, k.at_s, 1)
        after = None if rng.random() < k.for_good else uniform(rng, k.restart_after_s, 1)
        end = math.inf if after is None else at + after
        process = _free_agent(rng, k.processes, at, end, busy)
        if process is None:
            return []
        return [Rule(name=name, kill=Kill(process=process, at_s=at, restart_after_s=after))]
    if kind == "freeze":
        f = faults.freeze
        assert f is not None
        at, length = uniform(rng, f.at_s, 1), uniform(rng, f.for_s, 1)
        process = _free_agent(rng, f.processes, at, at + length, busy)
        if process is None:
            return []
        return [Rule(name=name, freeze=Freeze(process=process, at_s=at, for_s=length))]
    return _message_rules(faults, kind, name, rng)


def _free_agent(
    rng: random.Random,
    agents: Sequence[AgentName],
    start: float,
    end: float,
    busy: dict[str, list[tuple[float, float]]],
) -> AgentName | None:
    """An agent without a process fault in [start, end) yet (a plan may not overlap them)."""
    order = list(agents)
    rng.shuffle(order)
    for agent in order:
        if all(end <= s or e <= start for s, e in busy.get(agent, [])):
            busy.setdefault(agent, []).append((start, end))
            return agent
    return None


def _message_rules(faults: Faults, kind: Kind, name: str, rng: random.Random) -> list[Rule]:
    """One rule per window, all with the same action and filters."""
    if kind == "partition":
        p = faults.partition
        assert p is not None
        template = Rule(name=name, partition=Partition(process=rng.choice(p.processes)))
        windows = p.windows
    else:
        table: Targets = getattr(faults, kind)
        receivers = subset(rng, table.receivers) if table.receivers is not None else None
        template = Rule(name=name, keys=[rng.choice(table.keys)], receivers=receivers)
        template = _with_action(template, kind, faults, rng)
        windows = getattr(table, "windows")  # noqa: B009 (every message kind has windows)
    rules = []
    for j, (start, end) in enumerate(_windows(windows, rng)):
        rule_name = name if j == 0 else f"{name}w{j + 1}"
        rules.append(msgspec.structs.replace(template, name=rule_name, start_s=start, end_s=end))
    return rules


def _with_action(rule: Rule, kind: Kind, f: Faults, rng: random.Random) -> Rule:
    replace = msgspec.structs.replace
    if kind == "drop" and f.drop is not None:
        return replace(rule, drop=Drop(probability=uniform(rng, f.drop.probability)))
    if kind == "burst" and f.burst is not None:
        ge = GilbertElliott(
            p_good_to_bad=uniform(rng, f.burst.p_good_to_bad),
            p_bad_to_good=uniform(rng, f.burst.p_bad_to_good),
        )
        return replace(rule, drop=Drop(gilbert_elliott=ge))
    if kind == "delay" and f.delay is not None:
        ticks = whole(rng, f.delay.ticks)
        jitter = min(whole(rng, f.delay.jitter_ticks), ticks)
        return replace(rule, delay=Delay(ticks=ticks, jitter_ticks=jitter or None))
    if kind == "duplicate" and f.duplicate is not None:
        return replace(rule, duplicate=Duplicate(probability=uniform(rng, f.duplicate.probability)))
    if kind == "reorder" and f.reorder is not None:
        r = f.reorder
        hold = r.max_hold_ticks
        return replace(
            rule, reorder=Reorder(probability=uniform(rng, r.probability), max_hold_ticks=hold)
        )
    raise ValueError(f"no [faults.{kind}] table to draw a {kind} from")


def _windows(w: Windows, rng: random.Random) -> list[tuple[float | None, float | None]]:
    if rng.random() < w.forever:
        return [(None, None)]
    spans: list[tuple[float | None, float | None]] = []
    for _ in range(max(1, whole(rng, w.count))):
        start = uniform(rng, w.start_s, 1)
        end = max(round(start + uniform(rng, w.length_s, 1), 1), round(start + 0.1, 1))
        spans.append((start, end))
    return sorted(spans, key=lambda s: (s[0] or 0.0, s[1] or 0.0))


# ---- worlds


def draw_world(w: Worlds, base: Scenario, rng: random.Random) -> DrawnWorld:
    """A world around the scenario's box and robots that the team can solve.

    The construction: the truck stands in the open, ``truck_distance_m`` from the box at
    ``truck_bearing_rad`` from its heading. Obstacles stand only on the straight route between
    them, the first far enough from the start for the formation to see it and turn
    (``first_obstacle_m``), then ``spacing_m`` apart (room for a detour with the 3 m turn
    radius and the turn back, as in ``obstacles_row``), none within ``truck_clearance_m`` of
    the truck. A single obstacle has open ground on both sides; a gate leaves a gap of
    ``gap_width_m`` on the route and open ground beyond each post. So a way round every
    obstacle always exists; a world that fails the scenario checks (an obstacle on a robot at
    the start) is drawn again.
    """
    for _ in range(WORLD_ATTEMPTS):
        world = _world_once(w, base, rng)
        try:
            checked(scenario_with(base, world, base.name), "<drawn world>")
        except ScenarioError:
            continue
        return world
    raise ValueError(f"no drawn world passed the scenario checks in {WORLD_ATTEMPTS} tries")


def _world_once(w: Worlds, base: Scenario, rng: random.Random) -> DrawnWorld:
    box = base.box
    heading = box.theta_rad + uniform(rng, w.truck_bearing_rad)
    distance = uniform(rng, w.truck_distance_m, 2)
    ux, uy = math.cos(heading), math.sin(heading)
    nx, ny = -uy, ux  # left of the route
    speed = uniform(rng, w.truck_speed_mps) * rng.choice((-1.0, 1.0))
    truck = TruckSpec(
        x_m=round(box.x_m + distance * ux, 3),
        y_m=round(box.y_m + distance * uy, 3),
        theta_rad=round(heading, 4),
        vx_mps=round(speed * nx, 4),
        vy_mps=round(speed * ny, 4),
    )
    slots: list[float] = []
    along = uniform(rng, w.first_obstacle_m, 2)
    for _ in range(whole(rng, w.obstacles)):
        if along > distance - w.truck_clearance_m:
            break
        slots.append(along)
        along += uniform(rng, w.spacing_m, 2)
    gates = set(rng.sample(range(len(slots)), min(whole(rng, w.gates), len(slots))))
    obstacles: list[ObstacleSpec] = []
    for i, s in enumerate(slots):
        width, height = uniform(rng, w.obstacle_size_m, 2), uniform(rng, w.obstacle_size_m, 2)
        if i in gates:
            half_gap = uniform(rng, w.gap_width_m, 2) / 2.0
            offsets = [half_gap + height / 2.0, -(half_gap + height / 2.0)]
        else:
            offsets = [uniform(rng, w.offset_m, 2)]
        for off in offsets:
            obstacles.append(
                ObstacleSpec(
                    x_m=round(box.x_m + s * ux + off * nx, 3),
                    y_m=round(box.y_m + s * uy + off * ny, 3),
                    width_m=width,  # along the route
                    height_m=height,  # across it
                    theta_rad=round(heading, 4),
                )
            )
    n = w.noise
    noise = NoiseSpec(
        range_sigma_m=uniform(rng, n.range_sigma_m, 4),
        bearing_sigma_rad=uniform(rng, n.bearing_sigma_rad, 5),
        pose_sigma_m=uniform(rng, n.pose_sigma_m, 4),
        pose_sigma_rad=uniform(rng, n.pose_sigma_rad, 5),
    )
    return DrawnWorld(truck=truck, obstacles=obstacles, noise=noise)


def scenario_with(base: Scenario, world: DrawnWorld, name: str) -> Scenario:
    """The scenario with the drawn world in place of its own (not checked: see ``checked``)."""
    return msgspec.structs.replace(
        base,
        name=name,
        description=f"{base.name} with a world drawn by pushwatch hunt",
        truck_as_written=world.truck,
        obstacles=list(world.obstacles),
        noise=world.noise,
    )
