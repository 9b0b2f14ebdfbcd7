"""The hunt's report: outcomes by fault kind and intensity, as a table and a PNG."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from rich.table import Table

from pushwatch.faults.plan import Rule
from pushwatch.hunt.space import KINDS
from pushwatch.hunt.store import Outcome

BINS = 3
UNITS = {
    "drop": "p", "burst": "loss", "delay": "ticks", "duplicate": "p", "reorder": "p",
    "partition": "s", "kill": "s down", "freeze": "s",
}  # fmt: skip


def kind_of(rule: Rule) -> str:
    if rule.drop is not None and rule.drop.gilbert_elliott is not None:
        return "burst"
    return rule.action


def intensity(rule: Rule) -> float:
    """One number per rule, larger is harsher: probability, long-run burst loss, delay ticks,
    partition length, downtime (inf: for the whole run, or for good)."""
    start, end = rule.window
    if rule.drop is not None:
        ge = rule.drop.gilbert_elliott
        if ge is None:
            return float(rule.drop.probability or 0.0)
        total = ge.p_good_to_bad + ge.p_bad_to_good
        return ge.p_good_to_bad / total if total else 0.0
    if rule.delay is not None:
        return float(rule.delay.ticks or 0)
    if rule.duplicate is not None:
        return rule.duplicate.probability
    if rule.reorder is not None:
        return rule.reorder.probability
    if rule.partition is not None:
        return end - start
    if rule.kill is not None:
        return math.inf if rule.kill.restart_after_s is None else rule.kill.restart_after_s
    assert rule.freeze is not None
    return rule.freeze.for_s


@dataclass(frozen=True)
class Row:
    kind: str
    bin: str
    low: float
    cases: int
    failed: int
    invariants: dict[str, int]

    @property
    def rate(self) -> float:
        return self.failed / self.cases if self.cases else 0.0


def _bins(values: list[float]) -> list[tuple[float, float]]:
    finite = [v for v in values if math.isfinite(v)]
    spans: list[tuple[float, float]] = []
    if finite:
        low, high = min(finite), max(finite)
        width = (high - low) / BINS
        spans = (
            [(low + i * width, low + (i + 1) * width) for i in range(BINS)]
            if width
            else [(low, high)]
        )
    if any(not math.isfinite(v) for v in values):
        spans.append((math.inf, math.inf))
    return spans


def _bin_of(value: float, spans: list[tuple[float, float]]) -> int:
    for i, (low, high) in enumerate(spans):
        if value <= high or (not math.isfinite(value) and not math.isfinite(low)):
            return i
    return len(spans) - 1


def _label(kind: str, span: tuple[float, float]) -> str:
    if not math.isfinite(span[0]):
        return "for good" if kind == "kill" else "whole run"
    return f"{span[0]:.3g}–{span[1]:.3g} {UNITS[kind]}"


def rows(outcomes: list[Outcome]) -> list[Row]:
    """Per kind and intensity bin: the cases with such a rule (a case counts once per bin,
    at its harshest rule of that kind) and how many of them broke an invariant, and which."""
    found: list[Row] = []
    for kind in KINDS:
        per_case: list[tuple[float, Outcome]] = []
        for o in outcomes:
            levels = [intensity(r) for r in o.case.plan.rules if kind_of(r) == kind]
            if levels:
                per_case.append((max(levels), o))
        spans = _bins([v for v, _ in per_case])
        for i, span in enumerate(spans):
            members = [o for v, o in per_case if _bin_of(v, spans) == i]
            if not members:
                continue
            names = Counter(v.name for o in members for v in o.violations[:1])
            failed = sum(1 for o in members if o.failed)
            found.append(Row(kind, _label(kind, span), span[0], len(members), failed, dict(names)))
    none = [o for o in outcomes if not o.case.plan.rules]
    if none:
        names = Counter(v.name for o in none for v in o.violations[:1])
        found.append(
            Row("none", "no fault", 0.0, len(none), sum(o.failed for o in none), dict(names))
        )
    return found


def table(all_rows: list[Row], title: str) -> Table:
    t = Table(
        title=title,
        caption="a case counts in each kind it has, at its harshest rule of that kind; "
        "invariants: the first each failed case broke",
    )
    for name in ("kind", "intensity", "cases", "failed", "rate", "invariants"):
        t.add_column(
            name, justify="left" if name in ("kind", "intensity", "invariants") else "right"
        )
    for r in all_rows:
        names = ", ".join(f"{k} {n}" for k, n in sorted(r.invariants.items(), key=lambda x: -x[1]))
        t.add_row(r.kind, r.bin, str(r.cases), str(r.failed), f"{r.rate * 100:.0f}%", names or "–")
    return t


def plot(all_rows: list[Row], path: Path, title: str) -> Path:
    """One panel per fault kind: the share of cases that broke an invariant, per intensity."""
    from matplotlib.figure import Figure  # Agg through Figure.savefig: no pyplot, no display

    kinds = [k for k in (*KINDS, "none") if any(r.kind == k for r in all_rows)]
    fig = Figure(figsize=(3.2 * max(1, len(kinds)), 3.6), layout="constrained")
    axes = fig.subplots(1, max(1, len(kinds)), squeeze=False)[0]
    for ax, kind in zip(axes, kinds, strict=False):
        mine = [r for r in all_rows if r.kind == kind]
        xs = range(len(mine))
        ax.bar(xs, [r.rate for r in mine], color="tab:red", alpha=0.8)
        for x, r in zip(xs, mine, strict=True):
            ax.text(x, r.rate + 0.02, f"{r.failed}/{r.cases}", ha="center", fontsize=8)
        ax.set_xticks(list(xs), [r.bin for r in mine], rotation=30, ha="right", fontsize=7)
        ax.set(title=kind, ylim=(0, 1.1))
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].set_ylabel("share of cases failing an invariant")
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
