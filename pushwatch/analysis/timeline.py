"""A recording as typed, per-tick arrays: the one place the analysis reads an MCAP file.

Every payload is decoded with :func:`bus_schemas.codec.decode` (validated against the contract);
only the channels the analysis uses are read (no lidar, no box sensing). Time is simulation time:
``t_s`` is a message's ``header.stamp_ns`` in seconds, ``tick`` its control tick.

A message that arrives twice (same topic, same ``header.seq`` and ``tick``) is counted once, so
duplicated deliveries do not weigh twice in any metric; a restarted publisher, which numbers from
0 again at a later tick, is kept.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import PUSHERS, ROBOTS, TEAM_ROOT, relative_key, team_of_key
from bus_schemas.scenario import RobotSpec, ScenarioError, loads
from bus_schemas.team import formation_pushers, formation_team
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_reader import (
    RecordedMessage,
    iter_messages,
    read_channels,
    read_metadata,
)
from pushwatch.recording.topics import RunTopics, run_topics

__all__ = [
    "AnalysisError",
    "Commands",
    "Modes",
    "PerceptionSeries",
    "TimedEvent",
    "Timeline",
    "TruthSeries",
    "load_timeline",
    "recorded_teams",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

T = TypeVar("T", bound=m.Message)

# Which suffixes (after ``pushwatch/<run-id>/``) the analysis reads; the rest is skipped.
_WANTED_TYPES: tuple[type[m.Message], ...] = (
    m.GroundTruth,
    m.WorldDescription,
    m.RunSummary,
    m.WheelCommand,
    m.AgentState,
    m.Perception,
    m.Event,
    m.ClockTick,
    m.RoleRenewal,
    m.RoleAnnounce,
    m.RoleAward,
)
RoleMessage = m.RoleRenewal | m.RoleAnnounce | m.RoleAward


class AnalysisError(Exception):
    """A recording the analysis cannot use (unreadable, not ours, no ground truth). One line."""


@dataclass(frozen=True)
class TruthSeries:
    """Ground truth, one row per control tick in tick order (``n`` rows)."""

    tick: IntArray  # (n,)
    stamp_ns: IntArray  # (n,) simulation time
    box: FloatArray  # (n, 3) x_m, y_m, theta_rad
    truck: FloatArray  # (n, 3)
    robots: dict[str, FloatArray]  # name -> (n, 3)
    contact: dict[str, BoolArray]  # name -> (n,) box contact
    deviation_m: FloatArray  # (n,) as the simulator published it
    distance_to_goal_m: FloatArray  # (n,) as the simulator published it

    @property
    def t_s(self) -> FloatArray:
        return self.stamp_ns.astype(np.float64) / 1e9

    def __len__(self) -> int:
        return int(self.tick.shape[0])


@dataclass(frozen=True)
class Commands:
    """One robot's wheel commands, one row per answered tick (the last received for a tick)."""

    tick: IntArray
    stamp_ns: IntArray
    phi_l_radps: FloatArray
    phi_r_radps: FloatArray

    @property
    def t_s(self) -> FloatArray:
        return self.stamp_ns.astype(np.float64) / 1e9


@dataclass(frozen=True)
class Modes:
    """One robot's mode, from its AgentState messages in tick order."""

    tick: IntArray
    stamp_ns: IntArray
    mode: list[str]

    @property
    def t_s(self) -> FloatArray:
        return self.stamp_ns.astype(np.float64) / 1e9


@dataclass(frozen=True)
class PerceptionSeries:
    """The watcher's shared obstacle map over time: ``points[i]`` holds from ``tick[i]`` on.

    Consecutive identical maps share one array, so a long run costs memory only when it changes.
    """

    tick: IntArray
    stamp_ns: IntArray
    points: list[FloatArray]  # each (k, 2) world x_m, y_m
    destination: FloatArray  # (n, 2)
    destination_valid: BoolArray

    def at_tick(self, tick: int) -> FloatArray:
        """The map in use at ``tick`` (the latest published at or before it); empty before any."""
        i = int(np.searchsorted(self.tick, tick, side="right")) - 1
        return self.points[i] if i >= 0 else np.zeros((0, 2))


@dataclass(frozen=True)
class TimedEvent:
    topic: str
    tick: int
    stamp_ns: int
    kind: str
    source: str
    detail: str

    @property
    def t_s(self) -> float:
        return self.stamp_ns / 1e9


@dataclass(frozen=True)
class Timeline:
    path: str
    run_id: str
    metadata: dict[str, dict[str, str]]
    world: m.WorldDescription | None
    truth: TruthSeries
    commands: dict[str, Commands]
    modes: dict[str, Modes]
    perception: PerceptionSeries | None
    events: list[TimedEvent]
    summary: m.RunSummary | None
    clock: str | None  # from the ClockTick messages
    control_period_ns: int
    robots: tuple[str, ...]
    undecodable: int = 0  # messages that failed validation (skipped, counted)
    topics: list[str] = field(default_factory=list)
    # The formation's two pushers (left, right): the recorded scenario's initial holders of
    # pusher_1 and pusher_2 (recording_pushers); pusher_l and pusher_r of a table-form one.
    pushers: tuple[str, str] = PUSHERS
    # Every pusher of the formation, pusher_1 … pusher_k (recording_formation): the virtual
    # robot is their centroid, as the simulator takes it (sim/metrics.py).
    formation: tuple[str, ...] = PUSHERS
    # The role messages (renewals, announcements, awards) as recorded: analysis/roles.py.
    role_messages: tuple[RoleMessage, ...] = ()

    @property
    def end_tick(self) -> int:
        return int(self.truth.tick[-1])

    @property
    def end_s(self) -> float:
        return float(self.truth.stamp_ns[-1]) / 1e9


# ------------------------------------------------------------------------------------ loading


def _run_topics(topics: Sequence[str], metadata: dict[str, dict[str, str]]) -> RunTopics:
    """The (single) run in the file and its bus topics, in either topic form."""
    found = run_topics(metadata, topics)
    if not any(codec.type_for_topic(t) is not None for t in found.keys):
        raise AnalysisError("no pushwatch bus channels in the recording")
    return found


class _Decoder:
    def __init__(self) -> None:
        self.failed = 0
        self._seen: dict[str, set[tuple[str, int, int]]] = defaultdict(set)

    def decode(self, kind: type[T], msg: RecordedMessage) -> T | None:
        try:
            decoded = codec.decode(kind, msg.payload)
        except codec.DecodeError:
            self.failed += 1
            return None
        h = decoded.header
        mark = (h.sender, h.seq, h.tick)
        seen = self._seen[msg.topic]
        if mark in seen:
            return None  # a duplicate delivery
        seen.add(mark)
        return decoded


def _pose_row(p: m.Pose2) -> tuple[float, float, float]:
    return (p.x_m, p.y_m, p.theta_rad)


def _truth_series(truths: Iterable[m.GroundTruth], robots: Sequence[str]) -> TruthSeries:
    by_tick: dict[int, m.GroundTruth] = {}
    for t in truths:
        by_tick.setdefault(t.header.tick, t)  # the first one received for a tick
    rows = [by_tick[k] for k in sorted(by_tick)]
    n = len(rows)
    robot_xyt = {name: np.zeros((n, 3)) for name in robots}
    contact = {name: np.zeros(n, dtype=np.bool_) for name in robots}
    for i, row in enumerate(rows):
        for r in row.robots:
            if r.name in robot_xyt:
                robot_xyt[r.name][i] = _pose_row(r.pose)
                contact[r.name][i] = r.box_contact
    return TruthSeries(
        tick=np.array([r.header.tick for r in rows], dtype=np.int64),
        stamp_ns=np.array([r.sim_time_ns for r in rows], dtype=np.int64),
        box=np.array([_pose_row(r.box) for r in rows], dtype=np.float64).reshape(n, 3),
        truck=np.array([_pose_row(r.truck) for r in rows], dtype=np.float64).reshape(n, 3),
        robots=robot_xyt,
        contact=contact,
        deviation_m=np.array([r.deviation_m for r in rows], dtype=np.float64),
        distance_to_goal_m=np.array([r.distance_to_goal_m for r in rows], dtype=np.float64),
    )


def _commands(cmds: Iterable[m.WheelCommand]) -> Commands:
    by_tick: dict[int, m.WheelCommand] = {}
    for c in cmds:
        by_tick[c.header.tick] = c  # the last received answers the tick (as the simulator does)
    rows = [by_tick[k] for k in sorted(by_tick)]
    return Commands(
        tick=np.array([c.header.tick for c in rows], dtype=np.int64),
        stamp_ns=np.array([c.header.stamp_ns for c in rows], dtype=np.int64),
        phi_l_radps=np.array([c.phi_l_radps for c in rows], dtype=np.float64),
        phi_r_radps=np.array([c.phi_r_radps for c in rows], dtype=np.float64),
    )


def _modes(states: Iterable[m.AgentState]) -> Modes:
    by_tick: dict[int, m.AgentState] = {}
    for s in states:
        by_tick[s.header.tick] = s
    rows = [by_tick[k] for k in sorted(by_tick)]
    return Modes(
        tick=np.array([s.header.tick for s in rows], dtype=np.int64),
        stamp_ns=np.array([s.header.stamp_ns for s in rows], dtype=np.int64),
        mode=[s.mode for s in rows],
    )


def _perception(items: Iterable[m.Perception]) -> PerceptionSeries | None:
    by_tick: dict[int, m.Perception] = {}
    for p in items:
        by_tick[p.header.tick] = p
    if not by_tick:
        return None
    rows = [by_tick[k] for k in sorted(by_tick)]
    points: list[FloatArray] = []
    previous: tuple[m.Point, ...] | None = None
    for row in rows:
        if previous is not None and row.obstacle_points == previous:
            points.append(points[-1])
        else:
            pts = np.array([(p.x_m, p.y_m) for p in row.obstacle_points], dtype=np.float64)
            points.append(pts.reshape(-1, 2))
        previous = row.obstacle_points
    return PerceptionSeries(
        tick=np.array([p.header.tick for p in rows], dtype=np.int64),
        stamp_ns=np.array([p.header.stamp_ns for p in rows], dtype=np.int64),
        points=points,
        destination=np.array(
            [(p.destination.x_m, p.destination.y_m) for p in rows], dtype=np.float64
        ).reshape(-1, 2),
        destination_valid=np.array([p.destination_valid for p in rows], dtype=np.bool_),
    )


def _in_order(found: Iterable[str], robots: Sequence[str]) -> list[str]:
    """Robots in the ground truth's order, then any others by name."""
    names = set(found)
    return [r for r in robots if r in names] + sorted(names - set(robots))


def _recorded_team(metadata: dict[str, dict[str, str]], team: str) -> tuple[RobotSpec, ...]:
    """The robots of team ``team`` of the recording's scenario; ValueError without it."""
    text = metadata.get("scenario", {}).get("toml")
    if not text:
        raise ValueError("no scenario in the recording")
    worlds = loads(text, "the recording's scenario").team_worlds()
    return next(w.scenario.team for w in worlds if w.name == team)


def recording_pushers(metadata: dict[str, dict[str, str]], team: str = "") -> tuple[str, str]:
    """The formation's pushers of a recorded run (of its team ``team`` with several): its
    scenario's initial holders of pusher_1 and pusher_2 (a team's ids); pusher_l and pusher_r
    for a recording without its scenario (or one this version cannot read), as every such
    recording was of the table-form team."""
    try:
        return formation_pushers(_recorded_team(metadata, team))
    except (ScenarioError, ValueError, StopIteration):
        return PUSHERS


def recording_formation(metadata: dict[str, dict[str, str]], team: str = "") -> tuple[str, ...]:
    """Every pusher of a recorded run's formation at the start, pusher_1 … pusher_k (its
    scenario's initial holders); pusher_l and pusher_r as for :func:`recording_pushers`."""
    try:
        return formation_team(_recorded_team(metadata, team))
    except (ScenarioError, ValueError, StopIteration):
        return PUSHERS


def _team_of_topic(topic: str) -> str:
    rel = relative_key(topic)
    return "" if rel is None else team_of_key(rel)[0]


def recorded_teams(path: str | os.PathLike[str]) -> tuple[str, ...]:
    """The teams of a recorded run of several (each with its own ground truth on
    ``/team/<name>/truth/state``), in their names' order; () for a run of one team."""
    try:
        channels = read_channels(os.fspath(path))
    except RecordingError as err:
        raise AnalysisError(str(err)) from None
    except OSError as err:
        raise AnalysisError(f"{os.fspath(path)}: {err.strerror or err}") from None
    teams = {
        _team_of_topic(c.topic)
        for c in channels
        if codec.type_for_topic(c.topic) is m.GroundTruth
        and (relative_key(c.topic) or "").startswith(f"{TEAM_ROOT}/")
    }
    return tuple(sorted(teams - {""}))


def _until(
    end: int,
    truths: list[m.GroundTruth],
    cmds: dict[str, list[m.WheelCommand]],
    states: dict[str, list[m.AgentState]],
) -> tuple[list[m.GroundTruth], dict[str, list[m.WheelCommand]], dict[str, list[m.AgentState]]]:
    """A team's series up to tick ``end``, its delivery (the others may have gone on)."""
    return (
        [t for t in truths if t.header.tick <= end],
        {r: [c for c in v if c.header.tick <= end] for r, v in cmds.items()},
        {r: [s for s in v if s.header.tick <= end] for r, v in states.items()},
    )


def load_timeline(path: str | os.PathLike[str], team: str = "") -> Timeline:
    """Read a recording into a :class:`Timeline` (of its team ``team`` in a run of several:
    that team's keys alone, as if it had run by itself).

    Raises :class:`AnalysisError` (one line) when the file cannot be read or holds no ground
    truth; validation failures of single messages are skipped and counted in ``undecodable``.
    """
    name = os.fspath(path)
    try:
        metadata = read_metadata(name)
        channels = read_channels(name)
        run = _run_topics([c.topic for c in channels], metadata)
        wanted = [
            t
            for t in run.keys
            if codec.type_for_topic(t) in _WANTED_TYPES and _team_of_topic(t) == team
        ]
        decoder = _Decoder()
        truths: list[m.GroundTruth] = []
        cmds: dict[str, list[m.WheelCommand]] = defaultdict(list)
        states: dict[str, list[m.AgentState]] = defaultdict(list)
        perceptions: list[m.Perception] = []
        events: list[TimedEvent] = []
        role_messages: list[RoleMessage] = []
        world: m.WorldDescription | None = None
        summary: m.RunSummary | None = None
        clock: str | None = None
        period_ns = 0
        for msg in iter_messages(name, keys=wanted):
            kind = codec.type_for_topic(msg.topic)
            if kind is m.GroundTruth:
                if (t := decoder.decode(m.GroundTruth, msg)) is not None:
                    truths.append(t)
            elif kind is m.WheelCommand:
                if (c := decoder.decode(m.WheelCommand, msg)) is not None:
                    cmds[c.robot].append(c)
            elif kind is m.AgentState:
                if (s := decoder.decode(m.AgentState, msg)) is not None:
                    states[s.robot].append(s)
            elif kind is m.Perception:
                if (p := decoder.decode(m.Perception, msg)) is not None:
                    perceptions.append(p)
            elif kind is m.Event:
                if (e := decoder.decode(m.Event, msg)) is not None:
                    h = e.header
                    events.append(
                        TimedEvent(msg.topic, h.tick, h.stamp_ns, e.kind, e.source, e.detail)
                    )
            elif kind in (m.RoleRenewal, m.RoleAnnounce, m.RoleAward):
                assert kind is not None
                if (role := decoder.decode(kind, msg)) is not None:
                    role_messages.append(role)  # type: ignore[arg-type]
            elif kind is m.WorldDescription:
                if world is None and (w := decoder.decode(m.WorldDescription, msg)) is not None:
                    world = w
            elif kind is m.RunSummary:
                if (r := decoder.decode(m.RunSummary, msg)) is not None:
                    summary = r
            elif (
                kind is m.ClockTick
                and clock is None
                and (k := decoder.decode(m.ClockTick, msg)) is not None
            ):
                clock, period_ns = k.clock, k.control_period_ns
    except RecordingError as err:
        raise AnalysisError(str(err)) from None
    except OSError as err:
        raise AnalysisError(f"{name}: {err.strerror or err}") from None
    if team and summary is not None:  # a team that delivered first: its run ends there
        truths, cmds, states = _until(summary.ticks, truths, cmds, states)
    if not truths:
        raise AnalysisError(f"{name}: no ground truth (truth/state) in the recording")
    names = [r.name for r in truths[0].robots]
    robots = tuple(r for r in ROBOTS if r in names) + tuple(r for r in names if r not in ROBOTS)
    pushers = recording_pushers(metadata, team)
    formation = recording_formation(metadata, team)
    if not set(formation) <= set(robots):
        raise AnalysisError(f"{name}: the ground truth has no pushers {', '.join(formation)}")
    if world is not None:
        period_ns = world.control_period_ns
    truth = _truth_series(truths, robots)
    if period_ns <= 0 and len(truth) > 1:
        period_ns = int(np.min(np.diff(truth.stamp_ns)))
    events.sort(key=lambda e: (e.stamp_ns, e.tick))
    return Timeline(
        path=name,
        run_id=run.run_id or "",
        metadata=metadata,
        world=world,
        truth=truth,
        commands={r: _commands(cmds[r]) for r in _in_order(cmds, robots)},
        modes={r: _modes(states[r]) for r in _in_order(states, robots)},
        perception=_perception(perceptions),
        events=events,
        summary=summary,
        clock=clock,
        control_period_ns=period_ns,
        robots=robots,
        undecodable=decoder.failed,
        topics=wanted,
        pushers=pushers,
        formation=formation,
        role_messages=tuple(role_messages),
    )
