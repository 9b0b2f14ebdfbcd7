"""What is in a recording, per channel: counts, rates, and what the bus lost or mangled.

Loss is judged from the publishers' own numbering (each message's ``header.seq``, see
:mod:`pushwatch.recording.seqcheck`), not from timing, so a slow channel is not a lossy one.
Only the header of each payload is decoded, with a small Struct that skips every other field.
A recording of several teams also says each team's verdict, from its summary
(``/team/<name>/truth/summary``): delivered, when, mean/max deviation, clearance, collisions
and wheel-limit violations.

Times and rates are in log time: simulated seconds in the files the recorder writes now
(:mod:`pushwatch.recording.log_time`), the wall clock in older ones; the report says which.
"""

from __future__ import annotations

import os
from datetime import UTC, datetime

import msgspec
from rich import box
from rich.console import Console
from rich.table import Table
from rich.text import Text

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import relative_key, team_of_key
from pushwatch.recording.log_time import LOG_TIME_SIMULATION, TIME_METADATA, log_time_kind
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_reader import is_indexed, iter_messages, read_metadata
from pushwatch.recording.seqcheck import Gap, SeqTracker
from pushwatch.recording.topics import run_topics
from pushwatch.terminal import human_console

__all__ = [
    "ChannelInfo",
    "RecordingReport",
    "TeamVerdict",
    "Totals",
    "build_table",
    "channel_report",
    "recording_report",
    "render_table",
    "report_json",
    "totals",
]


class _SeqHeader(msgspec.Struct):
    sender: str
    seq: int
    tick: int


class _Envelope(msgspec.Struct):  # unknown fields (the message body) are skipped, not parsed
    header: _SeqHeader


_ENVELOPE = msgspec.json.Decoder(_Envelope)


class ChannelInfo(msgspec.Struct, frozen=True):
    topic: str
    schema: str | None  # None on a schemaless channel
    count: int
    bytes: int  # payload bytes
    rate_hz: float  # messages per second of log time (simulated s) between the first and last
    first_log_time_ns: int
    last_log_time_ns: int
    senders: list[str]
    missing: int  # messages that never arrived, from gaps in seq
    gaps: list[Gap]
    duplicates: int
    out_of_order: int
    restarts: int  # publishers that started numbering again (a restarted process)
    no_header: int  # messages without a readable header: not checked for loss


class Totals(msgspec.Struct, frozen=True):
    channels: int
    messages: int
    bytes: int
    missing: int
    duplicates: int
    out_of_order: int
    restarts: int
    no_header: int
    first_log_time_ns: int | None
    last_log_time_ns: int | None
    duration_s: float


class TeamVerdict(msgspec.Struct, frozen=True):
    """One team's verdict in a recording of several teams, as its summary says."""

    team: str
    delivered: bool
    sim_time_s: float  # when it delivered, else the run's end
    mean_deviation_m: float
    max_deviation_m: float
    min_clearance_m: float | None
    collisions: int
    wheel_limit_violations: int

    def __str__(self) -> str:
        said = f"delivered at {self.sim_time_s:.1f} s" if self.delivered else "NOT delivered"
        gap = "" if self.min_clearance_m is None else f", clearance {self.min_clearance_m:.3f} m"
        return (
            f"team {self.team}: {said}, deviation mean {self.mean_deviation_m * 1000:.1f} mm "
            f"max {self.max_deviation_m * 1000:.1f} mm{gap}, {self.collisions} collisions, "
            f"{self.wheel_limit_violations} wheel-limit violations"
        )


def team_verdicts(path: str | os.PathLike[str], topics: list[str]) -> list[TeamVerdict]:
    """Each team's newest summary among ``topics`` (the file's), in the teams' names' order."""
    summaries = {}
    for topic in topics:
        rel = relative_key(topic)
        team, rest = team_of_key(rel) if rel is not None else ("", "")
        if team and rest == "truth/summary":
            summaries[topic] = team
    found: dict[str, TeamVerdict] = {}
    for message in iter_messages(path, keys=sorted(summaries)) if summaries else ():
        try:
            s = codec.decode(m.RunSummary, message.payload)
        except codec.DecodeError:
            continue
        found[summaries[message.topic]] = TeamVerdict(
            team=summaries[message.topic], delivered=s.success, sim_time_s=s.sim_time_s,
            mean_deviation_m=s.mean_deviation_m, max_deviation_m=s.max_deviation_m,
            min_clearance_m=s.min_clearance_m, collisions=s.obstacle_collisions,
            wheel_limit_violations=s.wheel_limit_violations,
        )  # fmt: skip
    return [found[team] for team in sorted(found)]


class RecordingReport(msgspec.Struct, frozen=True):
    path: str
    indexed: bool  # False: unfinished file, read up to its last complete chunk
    channels: list[ChannelInfo]
    totals: Totals
    run_id: str | None = None  # the run the file holds (metadata, or older files' topics)
    log_time: str = "receive"  # "simulation" (see pushwatch.recording.log_time) or "receive"
    clock: str = ""  # the run's clock ("lockstep", "realtime"), when the file says
    teams: list[TeamVerdict] = []  # a run of several teams: each team's verdict


class _Tally:
    """Running figures of one channel while the file is read."""

    __slots__ = ("bytes", "count", "first", "last", "no_header", "schema", "trackers")

    def __init__(self, schema: str | None, log_time_ns: int) -> None:
        self.schema = schema
        self.count = 0
        self.bytes = 0
        self.first = log_time_ns
        self.last = log_time_ns
        self.no_header = 0
        self.trackers: dict[str, SeqTracker] = {}

    def add(self, payload: bytes, log_time_ns: int) -> None:
        self.count += 1
        self.bytes += len(payload)
        self.last = log_time_ns  # messages come in log-time order
        try:
            header = _ENVELOPE.decode(payload).header
        except msgspec.DecodeError:
            self.no_header += 1
            return
        tracker = self.trackers.get(header.sender)
        if tracker is None:
            tracker = self.trackers[header.sender] = SeqTracker(header.sender)
        tracker.add(header.seq, header.tick)

    def info(self, topic: str) -> ChannelInfo:
        span_s = (self.last - self.first) / 1e9
        trackers = [self.trackers[name] for name in sorted(self.trackers)]
        gaps = [gap for tracker in trackers for gap in tracker.gaps]
        return ChannelInfo(
            topic=topic,
            schema=self.schema,
            count=self.count,
            bytes=self.bytes,
            rate_hz=(self.count - 1) / span_s if span_s > 0 else 0.0,
            first_log_time_ns=self.first,
            last_log_time_ns=self.last,
            senders=[tracker.sender for tracker in trackers],
            missing=sum(gap.missing for gap in gaps),
            gaps=gaps,
            duplicates=sum(tracker.duplicates for tracker in trackers),
            out_of_order=sum(tracker.out_of_order for tracker in trackers),
            restarts=sum(tracker.restarts for tracker in trackers),
            no_header=self.no_header,
        )


def channel_report(path: str | os.PathLike[str]) -> list[ChannelInfo]:
    """One entry per channel with messages, sorted by topic. Raises RecordingError."""
    tallies: dict[str, _Tally] = {}
    for message in iter_messages(path):
        tally = tallies.get(message.topic)
        if tally is None:
            tally = tallies[message.topic] = _Tally(message.schema_name, message.log_time_ns)
        tally.add(message.payload, message.log_time_ns)
    return [tallies[topic].info(topic) for topic in sorted(tallies)]


def totals(channels: list[ChannelInfo]) -> Totals:
    first = min((c.first_log_time_ns for c in channels), default=None)
    last = max((c.last_log_time_ns for c in channels), default=None)
    return Totals(
        channels=len(channels),
        messages=sum(c.count for c in channels),
        bytes=sum(c.bytes for c in channels),
        missing=sum(c.missing for c in channels),
        duplicates=sum(c.duplicates for c in channels),
        out_of_order=sum(c.out_of_order for c in channels),
        restarts=sum(c.restarts for c in channels),
        no_header=sum(c.no_header for c in channels),
        first_log_time_ns=first,
        last_log_time_ns=last,
        duration_s=0.0 if first is None or last is None else (last - first) / 1e9,
    )


def recording_report(path: str | os.PathLike[str]) -> RecordingReport:
    channels = channel_report(path)
    metadata = read_metadata(path)
    try:
        run_id = run_topics(metadata, (c.topic for c in channels)).run_id
    except RecordingError:  # an older file with several runs: the rows name them
        run_id = None
    clock = metadata.get(TIME_METADATA, {}).get("clock") or metadata.get("run", {}).get("clock")
    return RecordingReport(
        path=os.fspath(path),
        indexed=is_indexed(path),
        channels=channels,
        totals=totals(channels),
        run_id=run_id,
        log_time=log_time_kind(metadata),
        clock=clock or "",
        teams=team_verdicts(path, [c.topic for c in channels]),
    )


def report_json(report: RecordingReport) -> str:
    return msgspec.json.format(msgspec.json.encode(report), indent=2).decode()


# --- the table

_MAX_GAPS_SHOWN = 3


def _common_prefix(topics: list[str]) -> str:
    """The ``pushwatch/<run>/...`` all topics share, shown once in the title instead of per row.

    Whole key chunks only, and never a topic's last chunk, so no row is left empty.
    """
    if not topics:
        return ""
    split = [topic.split("/") for topic in topics]
    common: list[str] = []
    for chunks in zip(*split, strict=False):
        if any(chunk != chunks[0] for chunk in chunks):
            break
        common.append(chunks[0])
    common = common[: min(len(chunks) for chunks in split) - 1]
    if not any(common):  # run-independent topics share only their leading "/": keep it
        return ""
    return "/".join(common) + "/"


def _gaps_text(info: ChannelInfo) -> str:
    several = len(info.senders) > 1
    parts = []
    for gap in info.gaps[:_MAX_GAPS_SHOWN]:
        span = str(gap.first_seq) if gap.missing == 1 else f"{gap.first_seq}–{gap.last_seq}"
        parts.append(f"{gap.sender}:{span}" if several else span)
    if len(info.gaps) > _MAX_GAPS_SHOWN:
        parts.append(f"+{len(info.gaps) - _MAX_GAPS_SHOWN} more")
    return ", ".join(parts)


def _count(value: int, style: str) -> Text:
    return Text(str(value), style=style if value else "dim")


def _stamp(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


def build_table(report: RecordingReport) -> Table:
    prefix = _common_prefix([c.topic for c in report.channels])
    t = report.totals
    start = t.first_log_time_ns or 0
    title = f"{report.path}" + (f" — {prefix}…" if prefix else "")
    if report.run_id is not None and not prefix:
        title += f" — run {report.run_id}"
    simulated = report.log_time == LOG_TIME_SIMULATION
    over = "of simulation time" if simulated else "of wall-clock time"
    caption = f"{t.messages} messages on {t.channels} channels over {t.duration_s:.3f} s {over}"
    if report.clock:
        caption += f" ({report.clock})"
    if t.first_log_time_ns is not None:
        caption += f", from {_stamp(t.first_log_time_ns)}"
    if not report.indexed:
        caption += "\nNOT INDEXED: unfinished recording, read up to its last complete chunk"
    table = Table(
        title=title, caption=caption, show_footer=True, box=box.SIMPLE_HEAD, pad_edge=False
    )
    table.add_column("topic", "total", overflow="fold")
    table.add_column("schema", overflow="fold")
    table.add_column("msgs", str(t.messages), justify="right", no_wrap=True)
    table.add_column("Hz", justify="right", no_wrap=True)
    table.add_column("span s", justify="right", no_wrap=True)
    table.add_column("lost", _count(t.missing, "bold red"), justify="right", no_wrap=True)
    table.add_column("gaps", overflow="fold")
    table.add_column("dup", _count(t.duplicates, "yellow"), justify="right", no_wrap=True)
    table.add_column("late", _count(t.out_of_order, "yellow"), justify="right", no_wrap=True)
    restarts = t.restarts > 0  # a column only when a process restarted
    if restarts:
        table.add_column("restarts", _count(t.restarts, "yellow"), justify="right", no_wrap=True)
    for c in report.channels:
        first_s = (c.first_log_time_ns - start) / 1e9
        last_s = (c.last_log_time_ns - start) / 1e9
        row: list[str | Text] = [
            c.topic[len(prefix) :],
            (c.schema or "—").removeprefix("pushwatch."),
            str(c.count),
            f"{c.rate_hz:.1f}",
            f"{first_s:.2f}–{last_s:.2f}",
            _count(c.missing, "bold red"),
            _gaps_text(c),
            _count(c.duplicates, "yellow"),
            _count(c.out_of_order, "yellow"),
        ]
        if restarts:
            row.append(_count(c.restarts, "yellow"))
        table.add_row(*row)
    return table


def render_table(report: RecordingReport, console: Console | None = None) -> None:
    out = console or human_console()
    out.print(build_table(report))
    for verdict in report.teams:
        out.print(Text(str(verdict)))
