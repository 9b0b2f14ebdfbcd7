"""The run's summary for a person: a short report in the units people use, grouped.

The JSON report (:mod:`pushwatch.launch.report`) is for programs and keeps SI units and
snake_case keys; this is what `pushwatch run` prints at the end for whoever is watching:

    paper_static · seed 0 · lockstep — DELIVERED: box delivered to the truck
      outcome     45.0 s simulated in 450 ticks, 0.98 m from the truck, repeatable
      formation   deviation of d from d0: mean 0.9 mm, max 3.7 mm
      safety      0 obstacle collisions, 0 wheel-limit violations
      team a      DELIVERED at 45.1 s, 0.98 m from its truck, ...   (several teams: each)
      stalled     at sim 22.3 s (pusher_l): avoid_turn_r: no progress ...   (only if it did)
      speed       1.05 s wall (start-up 0.40 s, stepping 0.49 s), 91× real time
      recording   runs/paper_static-….mcap
    process   CPU s   peak MB   rejected
    ...

Pure: a RunReport in, rich renderables out (:func:`summary`).
"""

from __future__ import annotations

from rich.console import Group, RenderableType
from rich.table import Table
from rich.text import Text

from pushwatch.launch.report import RunReport


def summary(report: RunReport) -> Group:
    parts: list[RenderableType] = [_headline(report), _facts(report)]
    costs = _process_table(report)
    if costs is not None:
        parts.append(costs)
    return Group(*parts)


def _headline(r: RunReport) -> Text:
    verdict = ("DELIVERED", "bold green") if r.success else ("FAILED", "bold red")
    line = Text(f"{r.scenario} · seed {r.seed} · {r.clock} — ")
    line.append(verdict[0], style=verdict[1])
    line.append(f": {r.reason}")
    if r.recording_error:
        line.append(" — the RECORDING FAILED", style="bold red")
    return line


def _facts(r: RunReport) -> Table:
    table = Table.grid(padding=(0, 2))
    table.add_column(style="cyan")
    table.add_column()
    for label, text in _fact_rows(r):
        table.add_row(label, text)
    return table


def _fact_rows(r: RunReport) -> list[tuple[str, str]]:
    rows = [("outcome", _outcome(r))]
    if r.mean_deviation_m is not None and r.max_deviation_m is not None:
        rows.append(
            (
                "formation",
                f"deviation of d from d0: mean {_mm(r.mean_deviation_m)}, "
                f"max {_mm(r.max_deviation_m)}",
            )
        )
    rows.append(("safety", _safety(r)))
    rows += [(f"team {t.team}", str(t)) for t in r.teams]
    if r.stall is not None:
        rows.append(("stalled", str(r.stall)))
    rows += [("exit", str(e)) for e in r.unplanned_exits]
    rows.append(("speed", _speed(r)))
    rows.append(("recording", _recording(r)))
    return rows


def _outcome(r: RunReport) -> str:
    parts = [f"{r.sim_time_s:.1f} s simulated"]
    if r.ticks is not None:
        parts[0] += f" in {r.ticks} ticks"
    if r.final_distance_m is not None:
        parts.append(f"{r.final_distance_m:.2f} m from the truck")
    if r.deterministic is not None:
        parts.append(
            "repeatable"
            if r.deterministic
            else "not repeatable (realtime, a deadline or a restart)"
        )
    return ", ".join(parts)


def _safety(r: RunReport) -> str:
    parts = [
        _count(r.obstacle_collisions, "obstacle collision"),
        _count(r.wheel_limit_violations, "wheel-limit violation"),
    ]
    if r.min_clearance_m is not None:
        parts.append(f"box at least {r.min_clearance_m * 100:.1f} cm from any obstacle")
    if r.max_drive_without_box_m:
        parts.append(f"a pusher drove {r.max_drive_without_box_m:.2f} m without the box")
    return ", ".join(parts)


def _speed(r: RunReport) -> str:
    text = f"{r.wall_time_s:.2f} s wall"
    phases = []
    if r.startup_s is not None:
        phases.append(f"start-up {r.startup_s:.2f} s")
    if r.stepping_s is not None:
        phases.append(f"stepping {r.stepping_s:.2f} s")
    if phases:
        text += f" ({', '.join(phases)})"
    if r.real_time_factor is not None:
        text += f", {r.real_time_factor:.0f}× real time"
    return text


def _recording(r: RunReport) -> str:
    if r.recording_error:
        return f"FAILED: {r.recording_error} (pushwatch recover rebuilds what was written)"
    return r.recording or "off"


def _process_table(r: RunReport) -> Table | None:
    names = sorted(set(r.cpu_s) | set(r.peak_rss_mb) | set(r.rejected_messages))
    if not names:
        return None
    table = Table(box=None, padding=(0, 2), show_edge=False, pad_edge=False)
    table.add_column("process", style="cyan")
    table.add_column("CPU s", justify="right")
    table.add_column("peak MB", justify="right")
    table.add_column("rejected", justify="right")
    for name in names:
        cpu, rss, rejected = (
            r.cpu_s.get(name),
            r.peak_rss_mb.get(name),
            r.rejected_messages.get(name, 0),
        )
        if cpu is None and rss is None and not rejected:
            continue  # a node of a composed run: its process is the one measured
        table.add_row(
            name,
            _maybe(cpu, "{:.2f}"),
            _maybe(rss, "{:.0f}"),
            str(rejected),
        )
    return table


def _mm(metres: float) -> str:
    return f"{metres * 1000:.1f} mm"


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def _maybe(value: float | None, fmt: str) -> str:
    return "–" if value is None else fmt.format(value)
