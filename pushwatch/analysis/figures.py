"""The run's figures as PNG files (matplotlib, Agg: no display needed).

- ``trajectories.png``: robots' and box's paths over the obstacles and the truck, the box's
  outline every few seconds (the paper's Figs. 4 and 6).
- ``deviation.png``: box and virtual robot (the pushers' centroid) paths, and the deviation
  |d(t) − d(0)| over time with its mean (the paper's Figs. 5 and 7).
- ``wheels.png``: every robot's wheel speeds against the limits [0, φ̇_MAX].
- ``modes.png``: each robot's mode over time.
- ``roles.png``: who held which role over time, the auctions and the awards (roles_figure.py).

Fault windows (events whose kind starts with ``fault``), process losses, collisions and lockstep
deadlines are marked on every time axis.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before anything draws: never a display

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon

from pushwatch.analysis import style
from pushwatch.analysis.holders import formation_rows
from pushwatch.analysis.metrics import (
    Metrics,
    deviation_series,
    virtual_robot_series,
    wheel_violations,
)
from pushwatch.analysis.roles_figure import plot_roles, role_rows
from pushwatch.analysis.timeline import Commands, Timeline

__all__ = [
    "FIGURE_NAMES",
    "plot_deviation",
    "plot_modes",
    "plot_trajectories",
    "plot_wheels",
    "write_figures",
]

FIGURE_NAMES = ("trajectories.png", "deviation.png", "wheels.png", "modes.png", "roles.png")
DPI = 120
TIME_LABEL = "simulation time [s]"


def _new_figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _verdict(timeline: Timeline, metrics: Metrics) -> str:
    scenario = metrics.scenario or "run"
    outcome = "delivered" if metrics.success else "FAILED"
    return (
        f"{scenario} (seed {metrics.seed}, {metrics.clock}) — {outcome} "
        f"at {metrics.sim_time_s:.1f} s"
    )


# ------------------------------------------------------------------------- (a) trajectories


def _map_figure(
    extent: style.Extent, *, legend_in: float, max_in: float = 12.0
) -> tuple[Figure, Axes]:
    """A figure whose one axes shows ``extent`` at equal scale, with room for a legend.

    Laid out by hand: a layout engine and a fixed aspect fight, and either the limits or the
    legend lose.
    """
    span_x = max(extent.x1 - extent.x0, 1e-9)
    span_y = max(extent.y1 - extent.y0, 1e-9)
    width = 6.5
    height = width * span_y / span_x
    if height > max_in:
        width, height = width * max_in / height, max_in
    if height < 3.0:
        width, height = width * 3.0 / height, 3.0
    left, right, bottom, top = 0.85, legend_in + 0.25, 0.65, 0.8
    fig_w, fig_h = left + width + right, bottom + height + top
    fig = Figure(figsize=(fig_w, fig_h))
    FigureCanvasAgg(fig)
    ax = fig.add_axes((left / fig_w, bottom / fig_h, width / fig_w, height / fig_h))
    ax.set_xlim(extent.x0, extent.x1)
    ax.set_ylim(extent.y0, extent.y1)
    ax.set_aspect("equal", adjustable="box")
    return fig, ax


def _draw_truck(ax: Axes, timeline: Timeline) -> None:
    width, depth = style.truck_size(timeline)
    truck = timeline.truth.truck
    start, end = truck[0], truck[-1]
    moved = math.hypot(float(end[0] - start[0]), float(end[1] - start[1])) > 1e-6
    if moved:
        ax.add_patch(
            Polygon(
                style.box_outline(start, width, depth),
                closed=True,
                fill=False,
                edgecolor=style.TRUCK_COLOUR,
                ls="--",
                lw=1.5,
                zorder=3,
                label="truck at start",
            )
        )
        ax.plot(truck[:, 0], truck[:, 1], color=style.TRUCK_COLOUR, ls=":", lw=1, zorder=3)
    ax.add_patch(
        Polygon(
            style.box_outline(end, width, depth),
            closed=True,
            facecolor=style.TRUCK_COLOUR,
            alpha=0.35,
            edgecolor=style.TRUCK_COLOUR,
            lw=1.5,
            zorder=3,
            label="truck at end" if moved else "truck (static target)",
        )
    )
    if timeline.world is not None:
        ax.add_patch(
            Circle(
                (float(end[0]), float(end[1])),
                timeline.world.goal_distance_m,
                fill=False,
                edgecolor=style.TRUCK_COLOUR,
                ls="-.",
                lw=1,
                zorder=3,
                label=f"goal: box centre within {timeline.world.goal_distance_m:g} m",
            )
        )


def plot_trajectories(timeline: Timeline, metrics: Metrics) -> Figure:
    truth = timeline.truth
    extent = style.world_extent(timeline)
    fig, ax = _map_figure(extent, legend_in=3.3)
    style.draw_obstacles(ax, timeline)
    _draw_truck(ax, timeline)
    if timeline.perception is not None and timeline.perception.points:
        mapped = timeline.perception.at_tick(timeline.end_tick)
        if mapped.size:
            ax.scatter(
                mapped[:, 0],
                mapped[:, 1],
                s=6,
                marker="s",
                color=style.MAPPED_COLOUR,
                zorder=4,
                label=f"obstacle cells mapped by the watcher ({len(mapped)})",
            )
    # the box every few seconds, start and end in bold
    width, depth = style.box_size(timeline)
    t = truth.t_s
    step_s = style.nice_step(float(t[-1] - t[0]), 12)
    marks = np.arange(float(t[0]), float(t[-1]), step_s)
    idx = sorted({int(np.searchsorted(t, s)) for s in marks} - {0})
    for j, i in enumerate(idx):
        ax.add_patch(
            Polygon(
                style.box_outline(truth.box[i], width, depth),
                closed=True,
                fill=False,
                edgecolor=style.BOX_COLOUR,
                lw=0.8,
                alpha=0.7,
                zorder=3,
                label=f"box every {step_s:g} s" if j == 0 else None,
            )
        )
    ax.add_patch(
        Polygon(
            style.box_outline(truth.box[0], width, depth),
            closed=True,
            fill=False,
            edgecolor=style.BOX_COLOUR,
            lw=2,
            ls="--",
            zorder=4,
            label="box at start",
        )
    )
    ax.add_patch(
        Polygon(
            style.box_outline(truth.box[-1], width, depth),
            closed=True,
            facecolor=style.BOX_COLOUR,
            alpha=0.5,
            edgecolor=style.BOX_COLOUR,
            lw=2,
            zorder=4,
            label="box at end",
        )
    )
    ax.plot(
        truth.box[:, 0], truth.box[:, 1], color=style.BOX_COLOUR, lw=2, zorder=4, label="box centre"
    )
    radius = style.robot_radius(timeline)
    for robot in timeline.robots:
        xy = truth.robots[robot]
        colour = style.robot_colour(robot, timeline.robots)
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.3, zorder=4, label=style.robot_label(robot))
        ax.add_patch(
            Circle(
                (float(xy[0, 0]), float(xy[0, 1])),
                radius,
                fill=False,
                edgecolor=colour,
                lw=1.2,
                zorder=5,
            )
        )
        style.draw_robot(ax, xy[-1], radius, colour)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, color="#dddddd", lw=0.6)
    ax.set_axisbelow(True)
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Line2D([], [], marker="o", ls="", mfc="none", mec="black", label="robot at start"),
        Line2D([], [], marker="o", ls="", mfc="grey", mec="black", label="robot at end (heading)"),
    ]
    box = ax.get_position()
    fig.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(box.x1 + 0.02, box.y1), fontsize=8
    )
    ax.set_title(f"Trajectories of the robots and the box\n{_verdict(timeline, metrics)}")
    return fig


# ------------------------------------------------------------------------- (b) deviation


def plot_deviation(timeline: Timeline, metrics: Metrics) -> Figure:
    truth = timeline.truth
    rows = formation_rows(timeline)
    distance, deviation, d0 = deviation_series(timeline, rows)
    virtual = virtual_robot_series(timeline, rows)
    fig = _new_figure(13.0, 5.5)
    grid = fig.add_gridspec(1, 2, width_ratios=(1.0, 1.6))
    ax_map = fig.add_subplot(grid[0, 0])
    style.draw_obstacles(ax_map, timeline)
    ax_map.plot(truth.box[:, 0], truth.box[:, 1], color=style.BOX_COLOUR, lw=2, label="box centre")
    ax_map.plot(
        virtual[:, 0],
        virtual[:, 1],
        color=style.VIRTUAL_COLOUR,
        lw=1.3,
        ls="--",
        label="virtual robot (pushers' centroid)",
    )
    ax_map.plot(*truth.box[0, :2], "o", color=style.BOX_COLOUR, ms=5)
    ax_map.plot(*virtual[0], "o", color=style.VIRTUAL_COLOUR, ms=5, mfc="none")
    ax_map.set_aspect("equal", adjustable="datalim")
    ax_map.set_xlabel("x [m]")
    ax_map.set_ylabel("y [m]")
    ax_map.grid(True, color="#dddddd", lw=0.6)
    ax_map.legend(loc="best", fontsize=8)
    ax_map.set_title("Box and virtual robot paths")

    ax = fig.add_subplot(grid[0, 1])
    t = truth.t_s
    mm = 1000.0
    ax.plot(t, deviation * mm, color=style.VIRTUAL_COLOUR, lw=1.2, label="|d(t) − d(0)|")
    mean_mm = metrics.mean_deviation_m * mm
    ax.axhline(
        mean_mm,
        color="black",
        ls="--",
        lw=1.2,
        label=f"mean {mean_mm:.3f} mm ({metrics.mean_deviation_m:.5f} m)",
    )
    i_max = int(np.nanargmax(deviation))
    ax.plot(
        t[i_max],
        deviation[i_max] * mm,
        "v",
        color=style.LOST_COLOUR,
        ms=7,
        label=f"max {metrics.max_deviation_m * mm:.3f} mm at {t[i_max]:.2f} s",
    )
    switches = sorted(
        {
            float(modes.t_s[i])
            for p in timeline.pushers
            if (modes := timeline.modes.get(p)) is not None
            for i in range(1, len(modes.mode))
            if modes.mode[i] != modes.mode[i - 1]
        }
    )
    for j, ts in enumerate(switches):
        ax.axvline(
            ts,
            color="#969696",
            lw=0.8,
            ls=(0, (2, 2)),
            zorder=0,
            label="a pusher switches mode" if j == 0 else None,
        )
    style.mark_events(ax, timeline, label=True, text=True)
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_ylim(bottom=0.0, top=max(float(np.nanmax(deviation)) * mm * 1.15, 1e-3))
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel("deviation |d(t) − d(0)| [mm]")
    ax.grid(True, color="#dddddd", lw=0.6)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(
        f"Deviation of d = |box centre − virtual robot| from d(0) = {d0:.3f} m "
        f"(d between {distance.min():.3f} and {distance.max():.3f} m)",
        fontsize=10,
    )
    fig.suptitle(f"Formation keeping — {_verdict(timeline, metrics)}")
    return fig


# ------------------------------------------------------------------------- (c) wheel speeds


def _applied(cmds: Commands, end_tick: int) -> Commands:
    """The commands the simulator applied: the one answering the final tick never is."""
    keep = cmds.tick < end_tick
    return Commands(
        tick=cmds.tick[keep],
        stamp_ns=cmds.stamp_ns[keep],
        phi_l_radps=cmds.phi_l_radps[keep],
        phi_r_radps=cmds.phi_r_radps[keep],
    )


def plot_wheels(timeline: Timeline, metrics: Metrics) -> Figure:
    robots = [r for r in timeline.robots if r in timeline.commands] or list(timeline.commands)
    phi_max = timeline.world.phi_max_radps if timeline.world is not None else None
    violations = wheel_violations(timeline)
    rows = max(len(robots), 1)
    fig = _new_figure(11.0, 2.3 * rows + 0.8)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    end_s = timeline.end_s
    for k, (ax, robot) in enumerate(zip(axes, robots, strict=False)):
        cmds = _applied(timeline.commands[robot], timeline.end_tick)
        t = np.append(cmds.t_s, end_s)
        colour = style.robot_colour(robot, timeline.robots)
        dark = style.darker(colour)
        for values, ls, lw, shade, name in (
            (cmds.phi_l_radps, "-", 2.0, colour, "left wheel φ̇_l"),
            (cmds.phi_r_radps, "--", 1.2, dark, "right wheel φ̇_r"),
        ):
            if len(values):
                ax.step(
                    t,
                    np.append(values, values[-1]),
                    where="post",
                    color=shade,
                    ls=ls,
                    lw=lw,
                    zorder=3,
                    label=name,
                )
        top = phi_max if phi_max is not None else 1.0
        data_max = max(
            [top, *(float(np.max(a)) for a in (cmds.phi_l_radps, cmds.phi_r_radps) if len(a))]
        )
        data_min = min(
            [0.0, *(float(np.min(a)) for a in (cmds.phi_l_radps, cmds.phi_r_radps) if len(a))]
        )
        pad = 0.08 * max(data_max - data_min, 1.0)
        lo, hi = data_min - pad, data_max + pad
        if phi_max is not None:
            ax.axhspan(phi_max, hi, color=style.FORBIDDEN_FACE, lw=0, zorder=0)
            ax.axhspan(lo, 0.0, color=style.FORBIDDEN_FACE, lw=0, zorder=0)
            ax.axhline(
                phi_max,
                color=style.LIMIT_COLOUR,
                ls="-.",
                lw=1,
                zorder=2,
                label=f"limits 0 and φ̇_MAX = {phi_max:g} rad/s" if k == 0 else None,
            )
            ax.axhline(0.0, color=style.LIMIT_COLOUR, ls="-.", lw=1, zorder=2)
        bad = [v for v in violations if v.robot == robot]
        if bad and phi_max is not None:
            off = [
                (v.t_s, value)
                for v in bad
                for value in (v.phi_l_radps, v.phi_r_radps)
                if not 0.0 <= value <= phi_max
            ]
            ax.plot(
                [x for x, _ in off],
                [y for _, y in off],
                "x",
                color=style.LOST_COLOUR,
                ms=8,
                mew=2,
                label=f"limit violated ({len(bad)} command(s))",
            )
        style.mark_events(ax, timeline, label=k == 0, text=k == 0)
        ax.set_ylim(lo, hi)
        ax.set_ylabel(f"{robot}\n[rad/s]")
        ax.grid(True, color="#dddddd", lw=0.6)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    axes[-1].set_xlabel(TIME_LABEL)
    axes[-1].set_xlim(float(timeline.truth.t_s[0]), end_s)
    count = "n/a" if metrics.wheel_limit_violations is None else str(metrics.wheel_limit_violations)
    fig.suptitle(
        f"Wheel speed commands (as applied each tick) against the limits [0, φ̇_MAX] — "
        f"{count} violation(s)\n"
        f"{_verdict(timeline, metrics)}"
    )
    return fig


# ------------------------------------------------------------------------- (d) modes


def _segments(
    ticks_s: np.ndarray, modes: list[str], end_s: float
) -> list[tuple[str, float, float]]:
    """(mode, start_s, end_s) for each run of one mode."""
    out: list[tuple[str, float, float]] = []
    for i, mode in enumerate(modes):
        start = float(ticks_s[i])
        if out and out[-1][0] == mode:
            continue
        if out:
            out[-1] = (out[-1][0], out[-1][1], start)
        out.append((mode, start, start))
    if out:
        out[-1] = (out[-1][0], out[-1][1], max(end_s, out[-1][1]))
    return out


def plot_modes(timeline: Timeline, metrics: Metrics) -> Figure:
    robots = [r for r in timeline.robots if r in timeline.modes] + [
        r for r in timeline.modes if r not in timeline.robots
    ]
    order: list[str] = []
    for robot in robots:
        for mode in timeline.modes[robot].mode:
            if mode not in order:
                order.append(mode)
    palette = [
        "#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#76b7b2", "#edc948",
        "#b07aa1", "#ff9da7", "#9c755f", "#bab0ac", "#86bcb6", "#d37295",
    ]  # fmt: skip
    colours = {mode: palette[i % len(palette)] for i, mode in enumerate(order)}
    fig = _new_figure(12.0, 1.1 * max(len(robots), 1) + 2.2)
    ax = fig.add_subplot()
    end_s = timeline.end_s
    span = max(end_s - float(timeline.truth.t_s[0]), 1e-9)
    for row, robot in enumerate(robots):
        modes = timeline.modes[robot]
        segments = _segments(modes.t_s, modes.mode, end_s)
        ax.broken_barh(
            [(s, max(e - s, span * 1e-4)) for _, s, e in segments],
            (row - 0.38, 0.76),
            facecolors=[colours[mode] for mode, _, _ in segments],
            edgecolor="white",
            lw=0.4,
        )
        for mode, s, e in segments:
            if (e - s) / span > 0.012 + 0.0062 * len(mode):  # the label fits inside
                ax.text((s + e) / 2, row, mode, ha="center", va="center", fontsize=7, color="black")
    style.mark_events(ax, timeline, label=True, text=True)
    ax.set_yticks(
        range(len(robots)),
        [f"{style.robot_label(r)}\n{metrics.mode_switches.get(r, 0)} switches" for r in robots],
    )
    ax.set_ylim(len(robots) - 0.5, -0.5)
    ax.set_xlim(float(timeline.truth.t_s[0]), end_s)
    ax.set_xlabel(TIME_LABEL)
    ax.grid(True, axis="x", color="#dddddd", lw=0.6)
    ax.set_axisbelow(True)
    handles = [Patch(facecolor=colours[mode], label=mode) for mode in order]
    extra, _ = ax.get_legend_handles_labels()
    ax.legend(
        handles=handles + extra,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        title="mode",
    )
    ax.set_title(f"Mode of each robot over time — {_verdict(timeline, metrics)}")
    return fig


def plot_role_holders(timeline: Timeline, metrics: Metrics) -> Figure:
    return plot_roles(timeline, metrics, _new_figure(12.0, 0.9 * role_rows(timeline) + 2.2))


# ------------------------------------------------------------------------- all of them


def write_figures(timeline: Timeline, metrics: Metrics, out_dir: str | Path) -> list[Path]:
    """Write the five PNGs into ``out_dir`` (created); returns their paths."""
    directory = Path(out_dir)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, plot in zip(
        FIGURE_NAMES,
        (plot_trajectories, plot_deviation, plot_wheels, plot_modes, plot_role_holders),
        strict=True,
    ):
        fig = plot(timeline, metrics)
        path = directory / name
        fig.savefig(path, dpi=DPI)
        written.append(path)
    return written
