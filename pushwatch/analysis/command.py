"""``pushwatch analyze FILE.mcap [--out DIR] [--json] [--no-animation]``: exit codes and output.

Writes into ``out_dir`` (default ``<recording stem>_analysis/`` beside the file): the five
figures, ``run.gif`` (unless ``animate`` is false), ``analysis.json`` (the figures as printed
with ``--json``) and ``foxglove-layout.json`` (the Foxglove layout for this run's robots: for
the shipped robots the same for every run, ``deploy/foxglove/pushwatch-layout.json``).

A recording of several teams (a scenario's ``[[teams]]``) is analysed team by team, each from
its own keys as if it had run alone: each team's figures, plots and layout go into
``<out_dir>/<team>/``, and ``analysis.json`` holds ``teams``: each team's figures by name, and
``success``: every team's.

Exit codes: 0 the recording says the run succeeded (its RunSummary, else the recomputed
verdict), 1 it failed, 2 the input cannot be read or the output cannot be written (one line on
stderr, ``pushwatch: error: …``, never a traceback).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from rich import box
from rich.markup import escape
from rich.table import Table

from pushwatch.analysis.metrics import COMPARED_KEYS, Metrics, compute_metrics
from pushwatch.analysis.roles import RolesTimeline
from pushwatch.analysis.roles_figure import timeline_roles
from pushwatch.analysis.timeline import AnalysisError, Timeline, load_timeline, recorded_teams
from pushwatch.terminal import human_console

__all__ = ["EXIT_FAILED", "EXIT_OK", "EXIT_UNREADABLE", "analyze_command", "default_out_dir"]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_UNREADABLE = 2
GIF_NAME = "run.gif"
JSON_NAME = "analysis.json"
LAYOUT_NAME = "foxglove-layout.json"


def default_out_dir(path: str) -> Path:
    recording = Path(path)
    return recording.with_name(f"{recording.stem}_analysis")


def _fail(message: str) -> int:
    print(f"pushwatch: error: {' '.join(message.split())}", file=sys.stderr)
    return EXIT_UNREADABLE


def _load(path: str, team: str = "") -> Timeline:
    """The recording, or AnalysisError for anything that makes it unusable (never a traceback)."""
    if Path(path).is_dir():
        raise AnalysisError(f"{path}: is a directory, not a recording")
    try:
        return load_timeline(path, team)
    except AnalysisError:
        raise
    except Exception as err:  # whatever a damaged file trips: it is unreadable input
        raise AnalysisError(f"{path}: unreadable recording ({type(err).__name__}: {err})") from None


def _write_outputs(
    timeline: Timeline, metrics: Metrics, directory: Path, animate: bool
) -> dict[str, Any]:
    from pushwatch.analysis.animation import write_animation
    from pushwatch.analysis.figures import write_figures
    from pushwatch.viz.layout import foxglove_layout

    started = time.perf_counter()
    figures = write_figures(timeline, metrics, directory)
    figures_s = time.perf_counter() - started
    layout = directory / LAYOUT_NAME
    layout.write_text(json.dumps(foxglove_layout(robots=timeline.robots), indent=2))
    out: dict[str, Any] = {
        "out_dir": str(directory),
        "figures": [str(p) for p in figures],
        "foxglove_layout": str(layout),
        "figures_s": round(figures_s, 3),
        "animation": None,
    }
    if animate:
        gif = write_animation(timeline, directory / GIF_NAME)
        out["animation"] = str(gif.path)
        out["animation_s"] = round(gif.seconds, 3)
        out["animation_frames"] = gif.frames
        out["animation_bytes"] = gif.bytes
    return out


def _fmt(value: Any) -> str:
    """A value for a rich table cell (markup escaped)."""
    return escape(_plain(value))


def _plain(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    return str(value)


def _render(result: dict[str, Any], metrics: Metrics, timeline: Timeline) -> None:
    console = human_console()
    summary = timeline.summary
    title = escape(f"{result['recording']} — run {metrics.run_id}")
    table = Table(title=title, box=box.SIMPLE_HEAD, title_justify="left")
    table.add_column("figure")
    table.add_column("from the recording", justify="right")
    table.add_column("simulator's summary", justify="right")
    table.add_column("", justify="center")
    for key in COMPARED_KEYS:
        ours = getattr(metrics, key)
        if summary is None:
            theirs, mark = "—", ""
        else:
            theirs = _fmt(getattr(summary, key))
            mark = "[red]✗[/red]" if key in metrics.differences else "[green]✓[/green]"
        table.add_row(key, _fmt(ours), theirs, mark)
    console.print(table)
    if metrics.agrees_with_run is None:
        console.print("[yellow]no RunSummary in the recording: nothing to compare with[/yellow]")
    elif metrics.agrees_with_run:
        console.print("[green]the recording agrees with the simulator's summary[/green]")
    else:
        console.print(f"[red]disagrees with the summary on {', '.join(metrics.differences)}[/red]")

    extra = Table(box=box.SIMPLE_HEAD, title="more", title_justify="left")
    extra.add_column("")
    names = ["box", *timeline.robots]
    for name in names:
        extra.add_column(name, justify="right")
    extra.add_row(escape("path length [m]"), *(_fmt(metrics.path_length_m.get(n)) for n in names))
    extra.add_row(
        escape("min clearance to obstacles [m]"),
        *(_fmt(metrics.min_clearance_m.get(n)) for n in names),
    )
    extra.add_row("box contact ratio", *(_fmt(metrics.contact_ratio.get(n)) for n in names))
    extra.add_row("mode switches", *(_fmt(metrics.mode_switches.get(n)) for n in names))
    console.print(extra)
    modes = Table(box=box.SIMPLE_HEAD, title=escape("time in each mode [s]"), title_justify="left")
    modes.add_column("robot")
    modes.add_column("modes")
    for robot, times in metrics.time_in_mode_s.items():
        modes.add_row(
            escape(robot), escape(", ".join(f"{mode} {s:.2f}" for mode, s in times.items()))
        )
    console.print(modes)
    console.print(
        f"d(0) = {metrics.initial_distance_m:.4f} m; events: "
        + escape(", ".join(f"{k} ×{v}" for k, v in metrics.event_counts.items()) or "none")
    )
    roles = _roles(timeline)
    if roles.tenures:
        console.print(escape("roles over time (agent/*/role/*):"))
        for line in roles.lines():
            console.print("  " + escape(line))
    console.print(
        f"wrote {escape(result['out_dir'])}/ (figures, layout, {JSON_NAME}"
        + (f", {GIF_NAME})" if result.get("animation") else ")")
        + f" in {result['analysis_s']:.2f} s"
    )


def _roles(timeline: Timeline) -> RolesTimeline:
    return timeline_roles(timeline)


def _teams(path: str) -> tuple[str, ...]:
    if Path(path).is_dir():
        raise AnalysisError(f"{path}: is a directory, not a recording")
    try:
        return recorded_teams(path)
    except AnalysisError:
        raise
    except Exception as err:  # whatever a damaged file trips: it is unreadable input
        raise AnalysisError(f"{path}: not a readable recording ({err})") from None


def analyze_command(path: str, *, out_dir: str | None, as_json: bool, animate: bool) -> int:
    """Analyse one recording: print the figures, write the plots; see the module doc."""
    try:
        teams = _teams(path)
    except AnalysisError as err:
        return _fail(str(err))
    directory = Path(out_dir) if out_dir is not None else default_out_dir(path)
    if teams:
        return _analyze_teams(path, teams, directory, as_json=as_json, animate=animate)
    return _analyze_one(path, "", directory, as_json=as_json, animate=animate)


def _analyze_teams(
    path: str, teams: tuple[str, ...], directory: Path, *, as_json: bool, animate: bool
) -> int:
    """Each team as a run of its own, into ``directory/<team>/``; the whole in analysis.json."""
    codes, results = [], {}
    for team in teams:
        if not as_json:
            human_console().print(f"[bold]team {escape(team)}[/bold]")
        code = _analyze_one(path, team, directory / team, as_json=False, animate=animate,
                            quiet=as_json)  # fmt: skip
        if code == EXIT_UNREADABLE:
            return code
        codes.append(code)
        results[team] = json.loads((directory / team / JSON_NAME).read_text())
    combined = {"recording": path, "success": all(c == EXIT_OK for c in codes), "teams": results}
    try:
        (directory / JSON_NAME).write_text(json.dumps(combined, indent=2, allow_nan=False) + "\n")
    except OSError as err:
        return _fail(f"{directory}: cannot write: {err.strerror or err}")
    if as_json:
        sys.stdout.write(json.dumps(combined, allow_nan=False) + "\n")
        sys.stdout.flush()
    return EXIT_OK if combined["success"] else EXIT_FAILED


def _analyze_one(
    path: str, team: str, directory: Path, *, as_json: bool, animate: bool, quiet: bool = False
) -> int:
    """One run (or one team of a run of several): print its figures, write its plots."""
    started = time.perf_counter()
    try:
        timeline = _load(path, team)
    except AnalysisError as err:
        return _fail(str(err))
    metrics = compute_metrics(timeline)
    result: dict[str, Any] = {**metrics.as_dict(), "recording": path}
    result["roles"] = _roles(timeline).as_dict()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        result.update(_write_outputs(timeline, metrics, directory, animate))
        result["undecodable_messages"] = timeline.undecodable
        result["analysis_s"] = round(time.perf_counter() - started, 3)
        (directory / JSON_NAME).write_text(json.dumps(result, indent=2, allow_nan=False) + "\n")
    except OSError as err:
        return _fail(f"{directory}: cannot write: {err.strerror or err}")
    if as_json:
        sys.stdout.write(json.dumps(result, allow_nan=False) + "\n")
        sys.stdout.flush()
    elif not quiet:
        _render(result, metrics, timeline)
    if timeline.undecodable:
        print(
            f"pushwatch: warning: {timeline.undecodable} message(s) failed validation and were "
            "skipped",
            file=sys.stderr,
        )
    succeeded = timeline.summary.success if timeline.summary is not None else metrics.success
    return EXIT_OK if succeeded else EXIT_FAILED
