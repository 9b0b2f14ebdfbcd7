"""What every run of a hunt must satisfy: a run's report in, named violations out. Pure.

Safety holds in every space; liveness (``delivered``) only where the space says the team must
survive it. Each violation names its invariant, so a failure is kept, counted and shrunk by
name ("the *same* invariant still fails").

| name | holds when |
|---|---|
| ``verdict`` | the run ended with the simulator's verdict (no crash, hang or timeout) |
| ``finite`` | no NaN: the physics did not diverge, nothing unpublishable, every figure finite |
| ``collisions`` | 0 contacts between the box or any robot and an obstacle |
| ``wheel_limits`` | 0 commands outside [0, φ̇_MAX] |
| ``drove_without_box`` | no pusher drove more than the space's ``max_drive_without_box_m``
  while away from the box (a pusher that lost the box stops; sim/metrics.py) |
| ``box_clearance`` | the box kept more than ``min_box_clearance_m`` from every obstacle |
| ``deterministic`` | no lockstep deadline tripped, and (where checked) a second run recorded
  the same payloads, bit for bit |
| ``delivered`` | (survivable spaces) the box reached the truck within the time limit |
| ``formation`` | (where the space sets ``max_mean_deviation_m``) the formation held: the mean
  deviation of the box from the pushers' virtual robot stayed within it (a run "delivered" by
  two pushers of three, the third left behind, is no survival) |
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pushwatch.hunt.space import Invariants
from pushwatch.launch.report import RunReport

# In the order a failure is named by (the first violated one), the gravest first.
NAMES = (
    "verdict",
    "finite",
    "collisions",
    "wheel_limits",
    "drove_without_box",
    "box_clearance",
    "deterministic",
    "delivered",
    "formation",
)
_DIVERGED = ("physics diverged", "could not be published")
DEADLINE_TRIPPED = "a lockstep deadline tripped"  # seen in one run's report: can be shrunk


@dataclass(frozen=True)
class Violation:
    name: str
    detail: str


def violations(report: RunReport | None, error: str | None, limits: Invariants) -> list[Violation]:
    """Every invariant the run broke, in :data:`NAMES` order (none: the run is fine)."""
    if report is None:
        return [Violation("verdict", error or "no run report")]
    found: list[Violation] = []
    if report.ticks is None:  # a report, but without the simulator's verdict
        found.append(Violation("verdict", report.reason))
    found += _finite(report)
    if report.obstacle_collisions:
        found.append(Violation("collisions", f"{report.obstacle_collisions} obstacle contacts"))
    if report.wheel_limit_violations:
        n = report.wheel_limit_violations
        found.append(Violation("wheel_limits", f"{n} commands outside [0, φ̇_MAX]"))
    drove = report.max_drive_without_box_m
    if drove is not None and drove > limits.max_drive_without_box_m:
        found.append(
            Violation(
                "drove_without_box",
                f"a pusher drove {drove:.2f} m away from the box "
                f"(limit {limits.max_drive_without_box_m:g} m)",
            )
        )
    gap = report.min_clearance_m
    if gap is not None and gap <= limits.min_box_clearance_m:
        found.append(
            Violation(
                "box_clearance",
                f"the box came within {gap:.3f} m of an obstacle "
                f"(must stay above {limits.min_box_clearance_m:g} m)",
            )
        )
    if report.deterministic is False:
        found.append(Violation("deterministic", DEADLINE_TRIPPED))
    if limits.delivered and report.ticks is not None and not report.success:
        found.append(Violation("delivered", f"not delivered: {report.reason}"))
    found += _formation(report, limits)
    return sorted(found, key=lambda v: NAMES.index(v.name))


def _formation(report: RunReport, limits: Invariants) -> list[Violation]:
    bound, mean = limits.max_mean_deviation_m, report.mean_deviation_m
    if bound is None or mean is None or not math.isfinite(mean) or mean <= bound:
        return []
    detail = f"the formation did not hold: mean deviation {mean * 1000:.1f} mm (limit {bound:g} m)"
    return [Violation("formation", detail)]


def _finite(report: RunReport) -> list[Violation]:
    if report.reason.startswith(_DIVERGED):
        return [Violation("finite", report.reason)]
    figures = {
        "sim_time_s": report.sim_time_s,
        "final_distance_m": report.final_distance_m,
        "mean_deviation_m": report.mean_deviation_m,
        "max_deviation_m": report.max_deviation_m,
        "min_clearance_m": report.min_clearance_m,
        "max_drive_without_box_m": report.max_drive_without_box_m,
    }
    bad = [
        name for name, value in figures.items() if value is not None and not math.isfinite(value)
    ]
    return [Violation("finite", f"not finite: {', '.join(bad)}")] if bad else []


def not_reproduced(detail: str) -> Violation:
    """The determinism check's own finding: two runs of one case recorded different payloads."""
    return Violation("deterministic", detail)


def first(found: list[Violation]) -> str | None:
    """The name a failure is kept and shrunk by."""
    return found[0].name if found else None
