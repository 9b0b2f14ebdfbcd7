"""A GIF of the run: the world as the recording saw it, drawn with matplotlib, written by Pillow.

Box, robots (circles with a heading line) and their trails, obstacles, the truck with its goal
circle, the obstacle cells the watcher has mapped so far (from its shared Perception), and each
robot's mode. Frames are sampled every ``1 / frames_per_sim_s`` seconds of simulation time
(rounded to whole control ticks; fewer if the run is long, see ``max_frames``) and played at
``playback_fps``: the defaults play a run at about 2–2.5× real time (a 45 s run at 10 Hz control
makes 226 frames, ~2.6 MB, ~28 s of GIF) and hold the last frame for two seconds.

Speed: the static part (axes, obstacles, legend) is drawn once; each frame restores it and draws
only what moves (matplotlib blitting on the Agg canvas), then is mapped onto one shared palette.
``matplotlib.animation.Animation.save`` with its ``PillowWriter`` redraws the whole figure two
times per frame, which made a 45 s run take ~30 s on a loaded 2-core machine instead of a few.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon
from PIL import Image

from pushwatch.analysis import style
from pushwatch.analysis.metrics import deviation_series
from pushwatch.analysis.timeline import Timeline

__all__ = ["AnimationInfo", "frame_indices", "render_frames", "write_animation"]

FRAMES_PER_SIM_S = 4.0
PLAYBACK_FPS = 8
MAX_FRAMES = 240
HOLD_LAST_S = 2.0
DPI = 80
MAP_WIDTH_IN = 5.0


@dataclass(frozen=True)
class AnimationInfo:
    path: Path
    frames: int
    bytes: int
    seconds: float  # wall time it took to render and write
    sim_s_per_frame: float
    size_px: tuple[int, int]


def frame_indices(
    timeline: Timeline,
    *,
    frames_per_sim_s: float = FRAMES_PER_SIM_S,
    max_frames: int = MAX_FRAMES,
) -> list[int]:
    """Ground-truth rows to draw: evenly spaced in sim time, the last tick always included."""
    n = len(timeline.truth)
    period_s = max(timeline.control_period_ns, 1) / 1e9
    step = max(1, round(1.0 / (frames_per_sim_s * period_s)))
    step = max(step, math.ceil(n / max(max_frames - 1, 1)))
    picks = list(range(0, n, step))
    if picks[-1] != n - 1:
        picks.append(n - 1)
    return picks


def render_frames(timeline: Timeline, picks: list[int], *, dpi: int = DPI) -> list[Image.Image]:
    """One RGB image per ground-truth row in ``picks``."""
    truth = timeline.truth
    extent = style.world_extent(timeline, margin_m=0.8)
    aspect = (extent.y1 - extent.y0) / max(extent.x1 - extent.x0, 1e-9)
    height_in = min(max(MAP_WIDTH_IN * aspect, 3.5), 9.0) + 0.8
    fig = Figure(figsize=(MAP_WIDTH_IN + 2.3, height_in), dpi=dpi, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_xlim(extent.x0, extent.x1)
    ax.set_ylim(extent.y0, extent.y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, color="#e5e5e5", lw=0.5)
    ax.set_axisbelow(True)
    style.draw_obstacles(ax, timeline)

    moving: list[Artist] = []

    def animated(artist: Artist) -> Artist:
        artist.set_animated(True)  # left out of the background, drawn per frame
        moving.append(artist)
        return artist

    width, depth = style.box_size(timeline)
    t_width, t_depth = style.truck_size(timeline)
    radius = style.robot_radius(timeline)
    truck = Polygon(
        style.box_outline(truth.truck[0], t_width, t_depth),
        closed=True,
        facecolor=style.TRUCK_COLOUR,
        alpha=0.3,
        edgecolor=style.TRUCK_COLOUR,
        lw=1.2,
        zorder=2,
        label="truck",
    )
    ax.add_patch(truck)
    animated(truck)
    goal_m = timeline.world.goal_distance_m if timeline.world is not None else 1.0
    goal = Circle(
        (float(truth.truck[0, 0]), float(truth.truck[0, 1])),
        goal_m,
        fill=False,
        edgecolor=style.TRUCK_COLOUR,
        ls="-.",
        lw=0.8,
        zorder=2,
        label=f"goal ({goal_m:g} m)",
    )
    ax.add_patch(goal)
    animated(goal)
    mapped = ax.scatter(
        [], [], s=5, marker="s", color=style.MAPPED_COLOUR, zorder=3, label="mapped by watcher"
    )
    animated(mapped)
    (box_trail,) = ax.plot([], [], color=style.BOX_COLOUR, lw=1.2, zorder=3)
    animated(box_trail)
    box = Polygon(
        style.box_outline(truth.box[0], width, depth),
        closed=True,
        facecolor=style.BOX_COLOUR,
        alpha=0.55,
        edgecolor="black",
        lw=1.0,
        zorder=4,
        label="box",
    )
    ax.add_patch(box)
    animated(box)
    robots: dict[str, tuple[Circle, Line2D, Line2D]] = {}
    for robot in timeline.robots:
        colour = style.robot_colour(robot, timeline.robots)
        (trail,) = ax.plot([], [], color=colour, lw=0.9, alpha=0.8, zorder=3)
        circle = Circle(
            (float(truth.robots[robot][0, 0]), float(truth.robots[robot][0, 1])),
            radius,
            facecolor=colour,
            edgecolor="black",
            lw=0.6,
            zorder=5,
            label=style.robot_label(robot),
        )
        ax.add_patch(circle)
        (heading,) = ax.plot([], [], color="white", lw=1.3, zorder=6, solid_capstyle="round")
        for part in (trail, circle, heading):
            animated(part)
        robots[robot] = (circle, heading, trail)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    mode_names = [m for modes in timeline.modes.values() for m in modes.mode]
    widest = max((len(r) + 2 + len(m) for r in timeline.modes for m in mode_names), default=20)
    status = ax.text(
        1.02,
        0.0,
        "\n".join(["t = 000.0 s", "dev 00.00 mm", *(["x" * widest] * len(timeline.modes))]),
        transform=ax.transAxes,
        fontsize=7,
        family="monospace",
        va="bottom",
        ha="left",
    )
    scenario = timeline.world.scenario if timeline.world is not None else timeline.run_id
    title = ax.set_title(f"{scenario} — t = 000.0 s")
    # constrained layout once, with the widest texts in place; then frozen
    canvas.draw()  # type: ignore[no-untyped-call]
    fig.set_layout_engine("none")
    status.set_text("")
    title.set_text("")
    animated(status)
    animated(title)
    canvas.draw()  # type: ignore[no-untyped-call]
    background = canvas.copy_from_bbox(fig.bbox)  # type: ignore[no-untyped-call]

    _, deviation, _ = deviation_series(timeline)
    t = truth.t_s
    mode_at = {
        robot: (modes.tick, modes.mode) for robot, modes in timeline.modes.items() if modes.mode
    }
    frames: list[Image.Image] = []
    for i in picks:
        tick = int(truth.tick[i])
        box.set_xy(style.box_outline(truth.box[i], width, depth))
        box_trail.set_data(truth.box[: i + 1, 0], truth.box[: i + 1, 1])
        truck.set_xy(style.box_outline(truth.truck[i], t_width, t_depth))
        goal.set_center((float(truth.truck[i, 0]), float(truth.truck[i, 1])))
        for robot, (circle, heading, trail) in robots.items():
            x, y, theta = (float(v) for v in truth.robots[robot][i])
            circle.set_center((x, y))
            heading.set_data([x, x + radius * math.cos(theta)], [y, y + radius * math.sin(theta)])
            trail.set_data(truth.robots[robot][: i + 1, 0], truth.robots[robot][: i + 1, 1])
        if timeline.perception is not None:
            mapped.set_offsets(timeline.perception.at_tick(tick))
        dev = (
            "dev  –  (a pusher docking)"
            if np.isnan(deviation[i])
            else (f"dev {deviation[i] * 1000:5.2f} mm")
        )
        lines = [f"t = {t[i]:5.1f} s", dev]
        for robot, (ticks, names) in mode_at.items():
            j = int(np.searchsorted(ticks, tick, side="right")) - 1
            lines.append(f"{robot}: {names[j] if j >= 0 else '-'}")
        status.set_text("\n".join(lines))
        title.set_text(f"{scenario} — t = {t[i]:.1f} s")
        canvas.restore_region(background)  # type: ignore[no-untyped-call]
        for artist in moving:
            fig.draw_artist(artist)
        rgba = np.asarray(canvas.buffer_rgba())  # type: ignore[no-untyped-call]
        frames.append(Image.fromarray(rgba[..., :3].copy(), "RGB"))
    return frames


def _shared_palette(frames: list[Image.Image]) -> Image.Image:
    """One 256-colour palette for every frame, from the first and the last (which hold it all)."""
    first, last = frames[0], frames[-1]
    both = Image.new("RGB", (first.width + last.width, max(first.height, last.height)), "white")
    both.paste(first, (0, 0))
    both.paste(last, (first.width, 0))
    return both.quantize(colors=255, method=Image.Quantize.MEDIANCUT)


def write_animation(
    timeline: Timeline,
    path: str | Path,
    *,
    frames_per_sim_s: float = FRAMES_PER_SIM_S,
    playback_fps: int = PLAYBACK_FPS,
    max_frames: int = MAX_FRAMES,
    dpi: int = DPI,
) -> AnimationInfo:
    started = time.perf_counter()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    picks = frame_indices(timeline, frames_per_sim_s=frames_per_sim_s, max_frames=max_frames)
    frames = render_frames(timeline, picks, dpi=dpi)
    palette = _shared_palette(frames)
    indexed = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    frame_ms = round(1000 / playback_fps)
    durations = [frame_ms] * len(indexed)
    durations[-1] = max(frame_ms, round(HOLD_LAST_S * 1000))
    indexed[0].save(
        out,
        format="GIF",
        save_all=True,
        append_images=indexed[1:],
        duration=durations,
        loop=0,
        optimize=False,
        disposal=1,
    )
    t = timeline.truth.t_s
    sim_s_per_frame = float(t[picks[-1]] - t[picks[0]]) / max(len(picks) - 1, 1)
    return AnimationInfo(
        out,
        len(picks),
        out.stat().st_size,
        time.perf_counter() - started,
        sim_s_per_frame,
        frames[0].size,
    )
