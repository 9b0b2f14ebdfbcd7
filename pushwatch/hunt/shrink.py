"""Shrinking a failing case: smaller and smaller cases while the same invariant still fails.

Greedy and deterministic, in the manner of delta debugging and Hypothesis's shrinker, but on
the case's own structure: each pass lists every simpler neighbour of the current case, in a
fixed order, the biggest cuts first —

1. fewer rules (half of them, then each one);
2. a simpler world (an obstacle fewer, no noise, a standing truck);
3. each rule made smaller: the first or second half of its window (a rule for the whole run
   gets the first 60 s), a lower probability or shorter bursts, less delay and no jitter, one
   receiver, a shorter downtime for a kill or freeze;

— runs them ``batch`` at a time (in parallel on the pool), and moves to the first one in that
order that still fails. The order, not the finishing order, picks it, and runs are
deterministic, so the same failure always shrinks to the same case. It stops at a local
minimum (no neighbour fails: every remaining rule, window and figure is needed) or when the
budget of runs is spent (the result says which).

Why not Hypothesis's engine: it shrinks the byte stream a test drew its values from and
reruns the test in its own process, one example at a time. Our cases are drawn by
``random.Random`` from a space (same seed ⇒ same cases, resumable), each example is a
1–5 s run on a pool of warm workers, and the structure (rules, windows, obstacles) is known:
shrinking it directly needs tens of runs, run two at a time, where a byte-level shrinker
needs hundreds, run one at a time.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import msgspec

from bus_schemas.scenario import NoiseSpec
from pushwatch.faults.plan import Rule
from pushwatch.hunt.draw import Case

StillFails = Callable[[Sequence[Case]], Sequence[bool]]
Candidate = tuple[str, Case]  # what was made simpler, the simpler case

FOREVER_WINDOW_S = 60.0  # a rule for the whole run is first tried on its first minute
MIN_WINDOW_S = 0.2
MIN_PROBABILITY = 0.01
MIN_DOWNTIME_S = 0.2


@dataclass(frozen=True)
class Shrunk:
    case: Case
    steps: tuple[str, ...]  # each accepted simplification, in order
    tried: int  # candidate runs
    minimal: bool  # True: a local minimum; False: the budget ran out first


def shrink(case: Case, still_fails: StillFails, *, budget: int = 60, batch: int = 2) -> Shrunk:
    current, steps, tried = case, list[str](), 0
    while True:
        found: Candidate | None = None
        cands = list(candidates(current))
        for start in range(0, len(cands), max(1, batch)):
            if tried >= budget:
                return Shrunk(current, tuple(steps), tried, minimal=False)
            chunk = cands[start : start + min(max(1, batch), budget - tried)]
            results = still_fails([c for _, c in chunk])
            tried += len(chunk)
            found = next((cand for cand, bad in zip(chunk, results, strict=True) if bad), None)
            if found is not None:
                break
        if found is None:
            return Shrunk(current, tuple(steps), tried, minimal=True)
        steps.append(found[0])
        current = found[1]


def candidates(case: Case) -> Iterator[Candidate]:
    """Every simpler neighbour of ``case``, in the order they are tried."""
    yield from _fewer_rules(case)
    yield from _simpler_world(case)
    for i, rule in enumerate(case.plan.rules):
        for what, smaller in _smaller_rule(rule):
            yield f"{rule.name}: {what}", _with_rule(case, i, smaller)


def _with_rules(case: Case, rules: list[Rule]) -> Case:
    return msgspec.structs.replace(case, plan=msgspec.structs.replace(case.plan, rules=rules))


def _with_rule(case: Case, i: int, rule: Rule) -> Case:
    rules = list(case.plan.rules)
    rules[i] = rule
    return _with_rules(case, rules)


def _fewer_rules(case: Case) -> Iterator[Candidate]:
    rules = case.plan.rules
    n = len(rules)
    if n >= 4:
        half = n // 2
        yield (
            f"only rules {', '.join(r.name for r in rules[:half])}",
            _with_rules(case, rules[:half]),
        )
        yield (
            f"only rules {', '.join(r.name for r in rules[half:])}",
            _with_rules(case, rules[half:]),
        )
    for i, rule in enumerate(rules):
        yield f"without {rule.name}", _with_rules(case, [*rules[:i], *rules[i + 1 :]])


def _simpler_world(case: Case) -> Iterator[Candidate]:
    world = case.world
    if world is None:
        return
    replace = msgspec.structs.replace
    for j in range(len(world.obstacles)):
        fewer = [o for k, o in enumerate(world.obstacles) if k != j]
        yield f"without obstacle {j}", replace(case, world=replace(world, obstacles=fewer))
    if world.noise != NoiseSpec():
        yield "no sensor noise", replace(case, world=replace(world, noise=NoiseSpec()))
    truck = world.truck
    if truck.vx_mps or truck.vy_mps:
        still = replace(truck, vx_mps=0.0, vy_mps=0.0)
        yield "a standing truck", replace(case, world=replace(world, truck=still))


def _smaller_rule(rule: Rule) -> Iterator[tuple[str, Rule]]:
    replace = msgspec.structs.replace
    if not rule.is_process_fault:
        yield from _shorter_windows(rule)
        if rule.receivers is not None and len(rule.receivers) > 1:
            for r in rule.receivers:
                yield f"only receiver {r}", replace(rule, receivers=[r])
    if rule.drop is not None and rule.drop.probability is not None:
        for p in _lower(rule.drop.probability):
            yield f"drop probability {p:g}", replace(rule, drop=replace(rule.drop, probability=p))
    if rule.drop is not None and rule.drop.gilbert_elliott is not None:
        ge = rule.drop.gilbert_elliott
        for p in _lower(ge.p_good_to_bad):
            smaller = replace(ge, p_good_to_bad=p)
            yield (
                f"p_good_to_bad {p:g}",
                replace(rule, drop=replace(rule.drop, gilbert_elliott=smaller)),
            )
        if ge.p_bad_to_good < 1.0:
            back = round(min(1.0, max(ge.p_bad_to_good * 2.0, MIN_PROBABILITY)), 3)
            shorter = replace(ge, p_bad_to_good=back)
            yield (
                f"p_bad_to_good {back:g} (shorter bursts)",
                replace(rule, drop=replace(rule.drop, gilbert_elliott=shorter)),
            )
    if rule.delay is not None and rule.delay.ticks is not None:
        d = rule.delay
        if d.jitter_ticks:
            yield "no jitter", replace(rule, delay=replace(d, jitter_ticks=None))
        if d.ticks and d.ticks > 1:
            ticks = d.ticks // 2
            jitter = min(d.jitter_ticks, ticks) if d.jitter_ticks else None
            yield (
                f"delay {ticks} ticks",
                replace(rule, delay=replace(d, ticks=ticks, jitter_ticks=jitter or None)),
            )
    for action in ("duplicate", "reorder"):
        spec = getattr(rule, action)
        if spec is not None:
            for p in _lower(spec.probability):
                yield (
                    f"{action} probability {p:g}",
                    replace(rule, **{action: replace(spec, probability=p)}),
                )
    if rule.kill is not None:
        k = rule.kill
        if k.restart_after_s is None:
            yield "restarted after 2 s", replace(rule, kill=replace(k, restart_after_s=2.0))
        elif k.restart_after_s / 2.0 >= MIN_DOWNTIME_S:
            after = round(k.restart_after_s / 2.0, 2)
            yield (
                f"restarted after {after:g} s",
                replace(rule, kill=replace(k, restart_after_s=after)),
            )
    if rule.freeze is not None and rule.freeze.for_s / 2.0 >= MIN_DOWNTIME_S:
        f = rule.freeze
        for_s = round(f.for_s / 2.0, 2)
        yield f"frozen {for_s:g} s", replace(rule, freeze=replace(f, for_s=for_s))


def _shorter_windows(rule: Rule) -> Iterator[tuple[str, Rule]]:
    start, end = rule.window
    replace = msgspec.structs.replace
    if rule.end_s is None:
        end = start + FOREVER_WINDOW_S
        yield f"window [{start:g}, {end:g}) s", replace(rule, start_s=start, end_s=end)
        return
    half = round((end - start) / 2.0, 2)
    if half < MIN_WINDOW_S:
        return
    middle = round(start + half, 2)
    yield f"window [{start:g}, {middle:g}) s", replace(rule, start_s=start, end_s=middle)
    yield f"window [{middle:g}, {end:g}) s", replace(rule, start_s=middle, end_s=end)


def _lower(p: float) -> list[float]:
    """Lower probabilities to try: half, then nine tenths (a failure may need most of it)."""
    found: list[float] = []
    for q in (round(p * 0.5, 3), round(p * 0.9, 3)):
        if MIN_PROBABILITY <= q < p and q not in found:
            found.append(q)
    return found
