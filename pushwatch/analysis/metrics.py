"""A run's figures from its recording alone, and how they compare with the simulator's verdict.

The keys of ``pushwatch run --json`` are recomputed, not copied:

- ``success``: the box centre within ``goal_distance_m`` of the truck centre at the last tick.
- ``reason``: the detail of the simulator's ``run_finished`` event (an Event, not the summary).
- ``sim_time_s``, ``final_distance_m``: the last ground truth's stamp, and box–truck distance
  from its poses.
- ``mean_deviation_m`` / ``max_deviation_m``: d(t) = |box centre − virtual robot| (the midpoint
  of the pushers; k pushers: the centroid of all k, sim/metrics.py) from the ground-truth
  poses, deviation |d(t) − d(0)|; mean over every ground-truth tick (tick 0, where it is 0,
  included) in tick order, exactly as the simulator sums it.
- ``obstacle_collisions``: ``collision`` events.
- ``wheel_limit_violations``: commands (per robot, the last received for a tick) that the
  simulator went on to apply (tick before the last one) with a wheel outside [0, φ̇_MAX] by more
  than the simulator's rounding tolerance (1e-9 rad/s). Exact in lockstep; in realtime the
  simulator counts a command once per tick it reuses it, which a recording cannot always tell.
- ``seed``, ``clock``: the recorder's run metadata (else the clock ticks, else the summary).

Beyond those: path lengths, time in each mode and mode switches per robot, minimum clearance of
the box and each robot to the obstacles, each pusher's box-contact ratio, event counts.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bus_schemas import messages as m
from pushwatch.analysis.geometry import box_polygon_clearance, circle_polygon_clearance
from pushwatch.analysis.holders import FormationRow, formation_rows
from pushwatch.analysis.timeline import FloatArray, Timeline
from sim.metrics import virtual_robot_xy

__all__ = [
    "COMPARED_KEYS",
    "FLOAT_REL_TOL",
    "RUN_KEYS",
    "WHEEL_LIMIT_TOLERANCE_RADPS",
    "Metrics",
    "WheelViolation",
    "compute_metrics",
    "deviation_series",
    "differences",
    "virtual_robot_series",
    "wheel_violations",
]

WHEEL_LIMIT_TOLERANCE_RADPS = 1e-9  # the simulator's: rounding in an agent is not a violation
FLOAT_REL_TOL = 1e-9
FLOAT_ABS_TOL = 1e-12  # so that 0.0 against a last-bit 1e-18 is not a disagreement

# The keys `pushwatch run --json` promises, in its order.
RUN_KEYS = (
    "success",
    "reason",
    "sim_time_s",
    "final_distance_m",
    "mean_deviation_m",
    "max_deviation_m",
    "obstacle_collisions",
    "wheel_limit_violations",
    "seed",
    "clock",
)
# What is compared with the recorded RunSummary: those, and what else both sides know.
COMPARED_KEYS = (*RUN_KEYS, "scenario", "ticks", "deterministic")

RUN_FINISHED = "run_finished"
COLLISION = "collision"
LOCKSTEP_DEADLINE = "lockstep_deadline"


@dataclass(frozen=True)
class WheelViolation:
    robot: str
    tick: int
    t_s: float
    phi_l_radps: float
    phi_r_radps: float


@dataclass(frozen=True)
class Metrics:
    success: bool
    reason: str
    sim_time_s: float
    final_distance_m: float
    mean_deviation_m: float
    max_deviation_m: float
    obstacle_collisions: int
    wheel_limit_violations: int | None  # None: no world description, so no φ̇_MAX
    seed: int | None
    clock: str | None
    scenario: str | None
    ticks: int
    deterministic: bool | None
    run_id: str
    initial_distance_m: float  # d(0), box centre to the virtual robot (the pushers' centroid)
    path_length_m: dict[str, float]  # box, each robot, virtual_robot
    time_in_mode_s: dict[str, dict[str, float]]
    mode_switches: dict[str, int]
    min_clearance_m: dict[str, float | None]  # box and each robot; None without obstacles
    # per robot that held a pusher role: share of the ticks it held one touching the box
    contact_ratio: dict[str, float]
    event_counts: dict[str, int]
    agrees_with_run: bool | None  # None: no RunSummary in the recording to compare with
    differences: dict[str, dict[str, Any]]  # key -> {"recording": ours, "run": summary's}

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready, the `pushwatch run --json` keys first and in its order."""
        out: dict[str, Any] = {key: getattr(self, key) for key in RUN_KEYS}
        for key in (
            "scenario",
            "ticks",
            "deterministic",
            "run_id",
            "initial_distance_m",
            "path_length_m",
            "time_in_mode_s",
            "mode_switches",
            "min_clearance_m",
            "contact_ratio",
            "event_counts",
            "agrees_with_run",
            "differences",
        ):
            out[key] = getattr(self, key)
        return out


# ------------------------------------------------------------------------------ the pieces


def virtual_robot_series(
    timeline: Timeline, rows: Sequence[FormationRow] | None = None
) -> FloatArray:
    """The virtual robot's (x, y) per ground-truth tick: the centroid of every pusher of the
    formation then (two: their midpoint) — the role holders, who change with a takeover
    (holders.py) — by the simulator's own arithmetic (sim/metrics.py)."""
    robots = timeline.truth.robots
    out = np.empty((len(timeline.truth), 2))
    for i, row in enumerate(formation_rows(timeline) if rows is None else rows):
        first, *between, last = (robots[p] for p in row.members)
        more = ((float(p[i, 0]), float(p[i, 1])) for p in between)
        out[i] = virtual_robot_xy(
            (float(first[i, 0]), float(first[i, 1])), (float(last[i, 0]), float(last[i, 1])),
            *more,
        )  # fmt: skip
    return out


def contact_ratios(
    timeline: Timeline, rows: Sequence[FormationRow] | None = None
) -> dict[str, float]:
    """Per robot that held a pusher role (the start's pushers first, then each newcomer as it
    came): the share of the ground-truth ticks it was in the formation (holders.py) at which it
    touched the box. Without a takeover: the start's pushers over the whole run."""
    held: dict[str, list[bool]] = {}
    for i, row in enumerate(formation_rows(timeline) if rows is None else rows):
        for robot in row.members:
            held.setdefault(robot, []).append(bool(timeline.truth.contact[robot][i]))
    return {robot: float(np.mean(touching)) for robot, touching in held.items()}


def deviation_series(
    timeline: Timeline, rows: Sequence[FormationRow] | None = None
) -> tuple[FloatArray, FloatArray, float]:
    """(d(t), |d(t) − d(0)|, d(0)) per ground-truth tick, from the poses of the formation's
    pushers then; NaN at the ticks the simulator does not sample (a new pusher not at the box
    yet: holders.py), which the mean and max leave out as it does.

    Scalar ``math.hypot`` per tick, as the simulator computes it, so the figures agree to the
    last bit and not only within tolerance. ``rows``: formation_rows(timeline), if the caller
    has them already (replaying the role messages is the work).
    """
    box = timeline.truth.box
    rows = formation_rows(timeline) if rows is None else rows
    virtual = virtual_robot_series(timeline, rows)
    sampled = [row.sampled for row in rows]
    distance = np.empty(len(virtual))
    for i in range(len(virtual)):
        mid_x, mid_y = float(virtual[i, 0]), float(virtual[i, 1])
        distance[i] = math.hypot(float(box[i, 0]) - mid_x, float(box[i, 1]) - mid_y)
    d0 = float(distance[0])
    deviation = np.array(
        [abs(float(d) - d0) if ok else math.nan for d, ok in zip(distance, sampled, strict=True)]
    )
    return distance, deviation, d0


def _mean_in_order(values: Iterable[float]) -> float:
    total, count = 0.0, 0
    for v in values:
        total += v
        count += 1
    return total / count if count else 0.0


def wheel_violations(timeline: Timeline) -> list[WheelViolation]:
    """Applied commands with a wheel outside [0, φ̇_MAX] (see the module doc); [] without world."""
    if timeline.world is None:
        return []
    phi_max = timeline.world.phi_max_radps
    tol = WHEEL_LIMIT_TOLERANCE_RADPS
    end_tick = timeline.end_tick
    found: list[WheelViolation] = []
    for robot, cmds in timeline.commands.items():
        if robot not in timeline.robots:
            continue
        wheels = np.stack([cmds.phi_l_radps, cmds.phi_r_radps], axis=1)
        bad = ((wheels < -tol) | (wheels > phi_max + tol)).any(axis=1) & (cmds.tick < end_tick)
        for i in np.flatnonzero(bad):
            found.append(
                WheelViolation(
                    robot,
                    int(cmds.tick[i]),
                    float(cmds.stamp_ns[i]) / 1e9,
                    float(cmds.phi_l_radps[i]),
                    float(cmds.phi_r_radps[i]),
                )
            )
    found.sort(key=lambda v: (v.tick, v.robot))
    return found


def _path_length(xy: FloatArray) -> float:
    if xy.shape[0] < 2:
        return 0.0
    steps = np.diff(xy[:, :2], axis=0)
    return float(np.hypot(steps[:, 0], steps[:, 1]).sum())


def _mode_times(timeline: Timeline) -> tuple[dict[str, dict[str, float]], dict[str, int]]:
    """A mode holds from its state's stamp to the next state's (the last one to the run's end)."""
    end_ns = int(timeline.truth.stamp_ns[-1])
    times: dict[str, dict[str, float]] = {}
    switches: dict[str, int] = {}
    for robot, modes in timeline.modes.items():
        spent: dict[str, int] = {}
        stamps = [int(s) for s in modes.stamp_ns]
        for i, mode in enumerate(modes.mode):
            until = stamps[i + 1] if i + 1 < len(stamps) else max(end_ns, stamps[i])
            spent[mode] = spent.get(mode, 0) + (until - stamps[i])
        times[robot] = {mode: ns / 1e9 for mode, ns in spent.items()}
        switches[robot] = sum(1 for a, b in zip(modes.mode, modes.mode[1:], strict=False) if a != b)
    return times, switches


def _clearances(timeline: Timeline) -> dict[str, float | None]:
    world = timeline.world
    keys = ["box", *timeline.robots]
    if world is None or not world.obstacles:
        return dict.fromkeys(keys, None)
    truth = timeline.truth
    out: dict[str, float | None] = {}
    polygons = [
        np.array([(v.x_m, v.y_m) for v in poly.vertices], dtype=np.float64)
        for poly in world.obstacles
        if poly.vertices
    ]
    out["box"] = float(
        min(
            box_polygon_clearance(truth.box, world.box_width_m, world.box_depth_m, p).min()
            for p in polygons
        )
    )
    for robot in timeline.robots:
        centres = truth.robots[robot][:, :2]
        out[robot] = float(
            min(circle_polygon_clearance(centres, world.robot_radius_m, p).min() for p in polygons)
        )
    return out


def _seed(timeline: Timeline) -> int | None:
    text = timeline.metadata.get("run", {}).get("seed")
    if text is not None:
        try:
            return int(text)
        except ValueError:
            pass
    return None if timeline.summary is None else timeline.summary.seed


def _clock(timeline: Timeline) -> str | None:
    meta = timeline.metadata.get("run", {}).get("clock")
    if meta:
        return meta
    if timeline.clock is not None:
        return timeline.clock
    return None if timeline.summary is None else timeline.summary.clock


def _reason(timeline: Timeline, success: bool) -> str:
    finished = [e for e in timeline.events if e.kind == RUN_FINISHED]
    if finished:
        return finished[-1].detail
    if success:
        return "box delivered to the truck"
    return "the recording ends before the run finished"


def _equal(ours: Any, theirs: Any) -> bool:
    if isinstance(ours, bool) or isinstance(theirs, bool):
        return ours is theirs
    if isinstance(ours, float) or isinstance(theirs, float):
        if not isinstance(ours, int | float) or not isinstance(theirs, int | float):
            return False
        return math.isclose(ours, theirs, rel_tol=FLOAT_REL_TOL, abs_tol=FLOAT_ABS_TOL)
    return bool(ours == theirs)


def differences(
    ours: Mapping[str, Any], theirs: Mapping[str, Any], keys: Iterable[str] = RUN_KEYS
) -> dict[str, dict[str, Any]]:
    """Keys on which two sets of figures disagree (floats: 1e-9 relative), with both values.

    A key missing on either side counts as a difference (its value shows as None).
    """
    out: dict[str, dict[str, Any]] = {}
    for key in keys:
        a, b = ours.get(key), theirs.get(key)
        if key not in ours or key not in theirs or not _equal(a, b):
            out[key] = {"recording": a, "run": b}
    return out


def _summary_figures(summary: m.RunSummary) -> dict[str, Any]:
    return {key: getattr(summary, key) for key in COMPARED_KEYS}


# ------------------------------------------------------------------------------ all of it


def compute_metrics(timeline: Timeline) -> Metrics:
    truth = timeline.truth
    world = timeline.world
    box_last, truck_last = truth.box[-1], truth.truck[-1]
    final_distance = math.hypot(
        float(truck_last[0]) - float(box_last[0]), float(truck_last[1]) - float(box_last[1])
    )
    goal = world.goal_distance_m if world is not None else None
    if goal is None:  # no world description: the simulator's own distance decides
        success = timeline.summary.success if timeline.summary is not None else False
    else:
        success = final_distance <= goal
    rows = formation_rows(timeline)  # once: the deviation, the paths and the contact follow them
    _, deviation, d0 = deviation_series(timeline, rows)
    events = Counter(e.kind for e in timeline.events)
    clock = _clock(timeline)
    deterministic = (
        None if clock is None else (clock == "lockstep" and not events[LOCKSTEP_DEADLINE])
    )
    paths = {"box": _path_length(truth.box)}
    paths.update({robot: _path_length(truth.robots[robot]) for robot in timeline.robots})
    paths["virtual_robot"] = _path_length(virtual_robot_series(timeline, rows))
    times, switches = _mode_times(timeline)
    scenario = (
        world.scenario if world is not None else timeline.metadata.get("scenario", {}).get("name")
    )
    fields: dict[str, Any] = {
        "success": success,
        "reason": _reason(timeline, success),
        "sim_time_s": int(truth.stamp_ns[-1]) / 1e9,
        "final_distance_m": final_distance,
        "mean_deviation_m": _mean_in_order(float(d) for d in deviation if not math.isnan(d)),
        "max_deviation_m": float(np.nanmax(deviation)),
        "obstacle_collisions": events[COLLISION],
        "wheel_limit_violations": len(wheel_violations(timeline)) if world is not None else None,
        "seed": _seed(timeline),
        "clock": clock,
        "scenario": scenario,
        "ticks": timeline.end_tick,
        "deterministic": deterministic,
    }
    if timeline.summary is None:
        agrees: bool | None = None
        diffs: dict[str, dict[str, Any]] = {}
    else:
        diffs = differences(fields, _summary_figures(timeline.summary), COMPARED_KEYS)
        agrees = not diffs
    return Metrics(
        **fields,
        run_id=timeline.run_id,
        initial_distance_m=d0,
        path_length_m=paths,
        time_in_mode_s=times,
        mode_switches=switches,
        min_clearance_m=_clearances(timeline),
        contact_ratio=contact_ratios(timeline, rows),
        event_counts=dict(sorted(events.items())),
        agrees_with_run=agrees,
        differences=diffs,
    )
