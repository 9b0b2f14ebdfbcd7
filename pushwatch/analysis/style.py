"""Colours, labels and the drawing helpers that figures and the animation share."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import to_rgb
from matplotlib.patches import Circle, Polygon

from bus_schemas.keys import PUSHER_LEFT, PUSHER_RIGHT, WATCHER
from pushwatch.analysis.geometry import box_outlines
from pushwatch.analysis.timeline import FloatArray, TimedEvent, Timeline

ROBOT_COLOURS = {WATCHER: "#1f77b4", PUSHER_LEFT: "#2ca02c", PUSHER_RIGHT: "#ff7f0e"}
ROBOT_LABELS = {
    WATCHER: "watcher (q1)",
    PUSHER_LEFT: "pusher_l (q2)",
    PUSHER_RIGHT: "pusher_r (q3)",
}
_SPARE = ("#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
BOX_COLOUR = "#8c510a"
VIRTUAL_COLOUR = "#7b3294"
TRUCK_COLOUR = "#4d4d4d"
OBSTACLE_FACE = "#bdbdbd"
OBSTACLE_EDGE = "#252525"
MAPPED_COLOUR = "#e6550d"
FAULT_COLOUR = "#fec44f"
LIMIT_COLOUR = "#333333"
FORBIDDEN_FACE = "#fbe3e3"
LOST_COLOUR = "#cb181d"
COLLISION_COLOUR = "#000000"
DEADLINE_COLOUR = "#6a51a3"
FAULT_WINDOW_GAP_S = 0.5  # fault events closer than this shade one window


def robot_colour(robot: str, robots: Sequence[str]) -> str:
    if robot in ROBOT_COLOURS:
        return ROBOT_COLOURS[robot]
    extra = [r for r in robots if r not in ROBOT_COLOURS]
    return _SPARE[extra.index(robot) % len(_SPARE)] if robot in extra else _SPARE[0]


def darker(colour: str, factor: float = 0.55) -> tuple[float, float, float]:
    r, g, b = to_rgb(colour)
    return (r * factor, g * factor, b * factor)


def robot_label(robot: str) -> str:
    return ROBOT_LABELS.get(robot, robot)


def obstacle_polygons(timeline: Timeline) -> list[FloatArray]:
    if timeline.world is None:
        return []
    return [
        np.array([(v.x_m, v.y_m) for v in poly.vertices], dtype=np.float64)
        for poly in timeline.world.obstacles
        if len(poly.vertices) >= 3
    ]


def draw_obstacles(ax: Axes, timeline: Timeline, *, label: bool = True) -> None:
    for i, poly in enumerate(obstacle_polygons(timeline)):
        ax.add_patch(
            Polygon(
                poly,
                closed=True,
                facecolor=OBSTACLE_FACE,
                edgecolor=OBSTACLE_EDGE,
                hatch="///",
                linewidth=1.2,
                zorder=2,
                label="obstacle (ground truth)" if label and i == 0 else None,
            )
        )


def box_outline(pose: Sequence[float] | FloatArray, width_m: float, depth_m: float) -> FloatArray:
    corners: FloatArray = box_outlines(np.asarray(pose, dtype=np.float64), width_m, depth_m)[0]
    return corners


def truck_size(timeline: Timeline) -> tuple[float, float]:
    world = timeline.world
    return (world.truck_width_m, world.truck_depth_m) if world is not None else (2.0, 4.0)


def box_size(timeline: Timeline) -> tuple[float, float]:
    world = timeline.world
    return (world.box_width_m, world.box_depth_m) if world is not None else (1.6, 0.8)


def robot_radius(timeline: Timeline) -> float:
    return timeline.world.robot_radius_m if timeline.world is not None else 0.15


def draw_robot(
    ax: Axes, pose: Sequence[float] | FloatArray, radius_m: float, colour: str, **kw: object
) -> tuple[Circle, object]:
    """A robot as a circle with a heading line from its centre to its front."""
    x, y, theta = (float(v) for v in pose[:3])
    circle = Circle((x, y), radius_m, facecolor=colour, edgecolor="black", lw=0.8, zorder=5, **kw)
    ax.add_patch(circle)
    (line,) = ax.plot(
        [x, x + radius_m * math.cos(theta)],
        [y, y + radius_m * math.sin(theta)],
        color="white",
        lw=1.5,
        zorder=6,
        solid_capstyle="round",
    )
    return circle, line


def fault_windows(
    events: Sequence[TimedEvent], period_s: float
) -> list[tuple[float, float, int, list[str]]]:
    """Fault events grouped into shaded windows: (start_s, end_s, count, kinds)."""
    faults = sorted((e for e in events if e.kind.startswith("fault")), key=lambda e: e.stamp_ns)
    windows: list[tuple[float, float, int, list[str]]] = []
    for e in faults:
        if windows and e.t_s - windows[-1][1] <= FAULT_WINDOW_GAP_S:
            start, _, count, kinds = windows[-1]
            if e.kind not in kinds:
                kinds.append(e.kind)
            windows[-1] = (start, e.t_s + period_s, count + 1, kinds)
        else:
            windows.append((e.t_s, e.t_s + period_s, 1, [e.kind]))
    return windows


def mark_events(ax: Axes, timeline: Timeline, *, label: bool, text: bool) -> None:
    """Shade fault windows, mark process losses, collisions and lockstep deadlines."""
    period_s = max(timeline.control_period_ns, 1) / 1e9
    for i, (start, end, count, kinds) in enumerate(fault_windows(timeline.events, period_s)):
        ax.axvspan(
            start,
            end,
            color=FAULT_COLOUR,
            alpha=0.45,
            lw=0,
            zorder=0,
            label="fault injected" if label and i == 0 else None,
        )
        if text:
            ax.annotate(
                f"{'/'.join(kinds)} ×{count}" if count > 1 else kinds[0],
                (start, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(2, -2),
                textcoords="offset points",
                fontsize=7,
                va="top",
                color="#a63603",
            )
    marks = (
        ("process_lost", LOST_COLOUR, "-", "process lost"),
        ("collision", COLLISION_COLOUR, ":", "obstacle collision"),
        ("lockstep_deadline", DEADLINE_COLOUR, "--", "lockstep deadline"),
    )
    for kind, colour, style, name in marks:
        hits = [e for e in timeline.events if e.kind == kind]
        for i, e in enumerate(hits):
            ax.axvline(
                e.t_s,
                color=colour,
                ls=style,
                lw=1.4,
                zorder=1,
                label=name if label and i == 0 else None,
            )
            if text and kind == "process_lost":
                who = _process_of(e)
                ax.annotate(
                    f"{who} lost",
                    (e.t_s, 0.5),
                    xycoords=("data", "axes fraction"),
                    xytext=(3, 0),
                    textcoords="offset points",
                    fontsize=7,
                    rotation=90,
                    va="center",
                    color=colour,
                )
        if kind == "process_lost":
            for start, end in lost_spans(timeline.events, timeline.end_s):
                ax.axvspan(start, end, color="#000000", alpha=0.05, lw=0, zorder=0)


def lost_spans(events: Sequence[TimedEvent], end_s: float) -> list[tuple[float, float]]:
    """When each lost process was out of sight: from its ``process_lost`` to its next
    ``process_back`` (a link blip, a restart), or to the run's end if it never came back.
    The team holds still meanwhile; shading to the run's end made a 0.5 s blip look like a
    robot lost for good."""
    spans: list[tuple[float, float]] = []
    for i, e in enumerate(events):
        if e.kind != "process_lost":
            continue
        who = _process_of(e)
        back = next(
            (
                later.t_s
                for later in events[i + 1 :]
                if later.kind == "process_back" and _process_of(later) == who
            ),
            end_s,
        )
        spans.append((e.t_s, back))
    return spans


def _process_of(event: TimedEvent) -> str:
    """The process an event of the simulator's liveness names first (``pusher_l lost ...``)."""
    return event.detail.split()[0] if event.detail else event.source


def nice_step(span: float, target: int) -> float:
    """A round interval (1, 2, 2.5, 5 × 10^k) giving about ``target`` steps over ``span``."""
    if span <= 0 or target <= 0:
        return 1.0
    raw = span / target
    exponent = math.floor(math.log10(raw))
    for mantissa in (1.0, 2.0, 2.5, 5.0, 10.0):
        step = mantissa * 10.0**exponent
        if step >= raw:
            return step
    return 10.0 ** (exponent + 1)


@dataclass(frozen=True)
class Extent:
    x0: float
    x1: float
    y0: float
    y1: float


def world_extent(timeline: Timeline, margin_m: float = 1.0) -> Extent:
    """Bounds of everything drawn on a map: poses, box and truck outlines, obstacles."""
    truth = timeline.truth
    width, depth = box_size(timeline)
    t_width, t_depth = truck_size(timeline)
    parts = [truth.box[:, :2], *(truth.robots[r][:, :2] for r in timeline.robots)]
    half_box = math.hypot(width, depth) / 2.0
    half_truck = math.hypot(t_width, t_depth) / 2.0
    parts.append(truth.truck[:, :2] + half_truck)
    parts.append(truth.truck[:, :2] - half_truck)
    parts.append(truth.box[:, :2] + half_box)
    parts.append(truth.box[:, :2] - half_box)
    parts.extend(obstacle_polygons(timeline))
    xy = np.concatenate([p.reshape(-1, 2) for p in parts])
    return Extent(
        float(xy[:, 0].min()) - margin_m,
        float(xy[:, 0].max()) + margin_m,
        float(xy[:, 1].min()) - margin_m,
        float(xy[:, 1].max()) + margin_m,
    )
