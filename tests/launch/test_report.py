"""The RunReport: what `pushwatch run --json` prints, and reading it back."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import msgspec
import pytest

from bus_schemas import messages as m
from bus_schemas.keys import ROBOTS
from pushwatch.launch.launcher import Launch, Outcome, report_of
from pushwatch.launch.report import (
    ReportError,
    RunReport,
    decode_report,
    encode_report,
    last_report,
)
from pushwatch.launch.spec import RunSpec

# The keys of the line before the report was typed (`pushwatch run paper_static --json` at
# 262b6d6), in their order: they may only ever be added to.
KEYS_BEFORE = [
    "success", "reason", "sim_time_s", "wall_time_s", "final_distance_m", "mean_deviation_m",
    "max_deviation_m", "obstacle_collisions", "wheel_limit_violations", "seed", "clock",
    "scenario", "ticks", "deterministic", "run_id", "real_time_factor", "ticks_per_s",
    "stepping_s", "startup_s", "peak_rss_mb", "cpu_s", "rejected_messages", "recording",
]  # fmt: skip
# ...and the line itself, as a run printed it then.
LINE_BEFORE = (
    '{"success": true, "reason": "box delivered to the truck", "sim_time_s": 45.0, '
    '"wall_time_s": 3.123517645999982, "final_distance_m": 0.9790971394055393, '
    '"mean_deviation_m": 0.0009399668030462321, "max_deviation_m": 0.003735844870186522, '
    '"obstacle_collisions": 0, "wheel_limit_violations": 0, "seed": 0, "clock": "lockstep", '
    '"scenario": "paper_static", "ticks": 450, "deterministic": true, '
    '"run_id": "run-20261217-110010-bb15a4", "real_time_factor": 39.12821937685236, '
    '"ticks_per_s": 391.28219376852354, "stepping_s": 1.150065111999993, '
    '"startup_s": 1.6047194870000112, "peak_rss_mb": {"sim": 54.11328125, '
    '"watcher": 53.45703125, "pusher_l": 53.625, "pusher_r": 53.81640625}, '
    '"cpu_s": {"sim": 0.823666, "watcher": 0.47461499999999995, "pusher_l": 0.595442, '
    '"pusher_r": 0.568107}, "rejected_messages": {"pusher_l": 0, "pusher_r": 0, "watcher": 0, '
    '"sim": 0}, "recording": null}'
)
# Keys added since, in order: a line of before decodes, and encodes as itself plus these.
KEYS_ADDED = [
    "recording_error", "unplanned_exits", "min_clearance_m", "max_drive_without_box_m", "stall",
    "teams",
]  # fmt: skip
KEYS_NOW = [*KEYS_BEFORE, *KEYS_ADDED]


def test_the_line_of_before_decodes_and_encodes_back_to_itself() -> None:
    report = decode_report(LINE_BEFORE)
    assert report.success is True and report.ticks == 450 and report.recording is None
    assert report.peak_rss_mb["pusher_l"] == 53.625 and report.rejected_messages["sim"] == 0
    added = (
        ', "recording_error": null, "unplanned_exits": [], "min_clearance_m": null,'
        ' "max_drive_without_box_m": null, "stall": null, "teams": []}'
    )
    assert encode_report(report) == LINE_BEFORE[:-1] + added
    assert list(json.loads(encode_report(report))) == KEYS_NOW


def test_a_report_round_trips() -> None:
    report = decode_report(LINE_BEFORE)
    changed = msgspec.structs.replace(report, recording="runs/x.mcap", ticks=None)
    assert decode_report(encode_report(changed)) == changed
    assert decode_report(encode_report(changed).encode()) == changed


def test_the_line_is_one_line_spaced_as_before() -> None:
    report = decode_report(LINE_BEFORE)
    weird = msgspec.structs.replace(report, reason="a\nb")
    line = encode_report(weird)
    assert "\n" not in line and line == json.dumps(msgspec.to_builtins(weird))


def test_unknown_keys_are_ignored_and_missing_later_ones_default() -> None:
    newer = json.loads(LINE_BEFORE) | {"future_key": [1, 2]}
    assert decode_report(json.dumps(newer)) == decode_report(LINE_BEFORE)
    promised = [
        "success", "reason", "sim_time_s", "wall_time_s", "final_distance_m", "mean_deviation_m",
        "max_deviation_m", "obstacle_collisions", "wheel_limit_violations", "seed", "clock",
        "scenario", "run_id",
    ]  # fmt: skip
    older = decode_report(json.dumps({k: json.loads(LINE_BEFORE)[k] for k in promised}))
    assert older.ticks is None and older.peak_rss_mb == {} and older.recording is None


def test_what_is_not_a_report_is_refused_with_the_reason() -> None:
    without = json.loads(LINE_BEFORE)
    del without["reason"]
    with pytest.raises(ReportError, match="missing required field `reason`"):
        decode_report(json.dumps(without))
    with pytest.raises(ReportError, match=r"Expected `int`, got `str` - at `\$.seed`"):
        decode_report(LINE_BEFORE.replace('"seed": 0', '"seed": "0"'))
    with pytest.raises(ReportError, match="not a run report"):
        decode_report("[1, 2]")
    with pytest.raises(ReportError, match="no output"):
        last_report("\n \n")


def test_last_report_takes_the_last_non_blank_line() -> None:
    out = f"┌─ table ─┐\n{LINE_BEFORE}\n\n"
    assert last_report(out) == decode_report(LINE_BEFORE)
    assert last_report(out.encode()) == decode_report(LINE_BEFORE)
    with pytest.raises(ReportError):
        last_report(f"{LINE_BEFORE}\ntable after it")


# ---- what the launcher reports

SUMMARY = m.RunSummary(
    header=m.Header(sender="sim", seq=0, tick=450, stamp_ns=45_000_000_000),
    success=True, reason="box delivered to the truck", scenario="paper_static",
    sim_time_s=45.0, final_distance_m=0.98, mean_deviation_m=0.001, max_deviation_m=0.004,
    obstacle_collisions=0, wheel_limit_violations=1, ticks=450, seed=7, clock="lockstep",
    deterministic=True, rejected_messages=2, min_clearance_m=0.26, max_drive_without_box_m=0.1,
)  # fmt: skip


def outcome(summary: m.RunSummary | None, reason: str = "finished") -> Outcome:
    stepping = 1.5 if summary else None
    return Outcome(
        summary, reason, wall_s=3.0, startup_s=1.0, stepping_s=stepping,
        peak_rss_mb={"sim": 50.0, "watcher": None}, cpu_s={"sim": 0.5, "watcher": None},
        rejected={"watcher": 0, "sim": 2},
    )  # fmt: skip


def test_the_launcher_reports_the_verdict_and_its_own_figures() -> None:
    spec = RunSpec(scenario="scenarios/paper_static.toml", seed=7)
    launch = Launch(spec, "r1", "tcp/127.0.0.1:1", Path("runs/x.mcap"), ROBOTS)
    report = report_of(outcome(SUMMARY), launch)
    assert report == RunReport(
        success=True, reason="box delivered to the truck", sim_time_s=45.0, wall_time_s=3.0,
        final_distance_m=0.98, mean_deviation_m=0.001, max_deviation_m=0.004,
        obstacle_collisions=0, wheel_limit_violations=1, seed=7, clock="lockstep",
        scenario="paper_static", ticks=450, deterministic=True, run_id="r1",
        real_time_factor=30.0, ticks_per_s=300.0, stepping_s=1.5, startup_s=1.0,
        peak_rss_mb={"sim": 50.0, "watcher": None}, cpu_s={"sim": 0.5, "watcher": None},
        rejected_messages={"watcher": 0, "sim": 2}, recording="runs/x.mcap",
        min_clearance_m=0.26, max_drive_without_box_m=0.1,
    )  # fmt: skip
    assert list(json.loads(encode_report(report))) == KEYS_NOW


def test_a_failed_recording_is_reported_beside_the_verdict() -> None:
    spec = RunSpec(scenario="paper_static")
    launch = Launch(spec, "r1", "tcp/127.0.0.1:1", Path("runs/x.mcap"), ROBOTS)
    failed = dataclasses.replace(outcome(SUMMARY), recording_error="No space left (ENOSPC)")
    report = report_of(failed, launch)
    assert report.success is True and report.recording == "runs/x.mcap"
    assert report.recording_error == "No space left (ENOSPC)"
    assert report_of(outcome(SUMMARY), launch).recording_error is None


def test_without_a_verdict_the_run_failed_and_every_key_is_still_there() -> None:
    spec = RunSpec(scenario="scenarios/wall.toml", seed=3, clock="realtime", record=False)
    launch = Launch(spec, "r2", "tcp/127.0.0.1:1", None, ROBOTS)
    report = report_of(outcome(None, "interrupted by the user"), launch)
    assert (report.success, report.reason, report.sim_time_s) == (
        False, "interrupted by the user", 0.0
    )  # fmt: skip
    assert (report.seed, report.clock, report.scenario, report.run_id) == (
        3, "realtime", "scenarios/wall.toml", "r2"
    )  # fmt: skip
    assert report.final_distance_m is None and report.ticks is None and report.recording is None
    assert report.real_time_factor is None and report.ticks_per_s is None
    assert (report.obstacle_collisions, report.wheel_limit_violations) == (0, 0)
    assert list(json.loads(encode_report(report))) == KEYS_NOW  # ticks, deterministic: null


def test_without_a_verdict_the_time_reached_and_the_unplanned_exits_are_the_launchers() -> None:
    from pushwatch.launch.report import UnplannedExit

    spec = RunSpec(scenario="paper_static", restart="never")
    launch = Launch(spec, "r3", "tcp/127.0.0.1:1", None, ROBOTS)
    killed = UnplannedExit(
        process="pusher_l", signal="SIGKILL", exit_code=None, sim_time_s=8.6, restarted=False
    )
    ended = dataclasses.replace(
        outcome(None, "pusher_l killed by SIGKILL at sim 8.6 s (--restart never)"),
        sim_time_s=8.6,
        unplanned=[killed],
    )
    report = report_of(ended, launch)
    assert (report.success, report.sim_time_s, report.unplanned_exits) == (False, 8.6, [killed])
    assert decode_report(encode_report(report)) == report
    # With a verdict the simulator's time stands, and the exits are listed beside it.
    restarted = msgspec.structs.replace(killed, restarted=True, rejoin_s=0.6)
    delivered = dataclasses.replace(outcome(SUMMARY), sim_time_s=44.0, unplanned=[restarted])
    report = report_of(delivered, launch)
    assert report.sim_time_s == SUMMARY.sim_time_s and report.unplanned_exits == [restarted]


def _event(source: str, kind: str, tick: int, detail: str) -> bytes:
    from bus_schemas import codec

    header = m.Header(sender=source, seq=tick, tick=tick, stamp_ns=tick * 100_000_000)
    return codec.encode(m.Event(header=header, kind=kind, source=source, detail=detail))


def test_a_stall_heard_on_the_pushers_events_is_reported_with_its_time_and_reason() -> None:
    """Both pushers send formation_stalled; the earliest is the report's, with or without a
    verdict, and the JSON carries it; other events and other sources change nothing."""
    from bus_schemas.keys import RunKeys
    from pushwatch.launch.launcher import Monitor
    from pushwatch.launch.progress import ProgressView
    from pushwatch.launch.report import Stall

    keys = RunKeys("r4")
    monitor = Monitor(keys, ProgressView("paper_static", enabled=False), ROBOTS)
    why = "avoid_turn_r: no progress for 33 steps (bound 32)"
    monitor.on_event(keys.events("pusher_r"), _event("pusher_r", "formation_stalled", 224, why))
    monitor.on_event(keys.events("pusher_l"), _event("pusher_l", "formation_stalled", 223, why))
    monitor.on_event(keys.events("pusher_l"), _event("pusher_l", "box_lost", 100, "not seen"))
    forged = _event("pusher_r", "formation_stalled", 5, "forged")  # source is not the key's
    monitor.on_event(keys.events("watcher"), forged)
    stall = Stall(pusher="pusher_l", sim_time_s=22.3, reason=why)
    assert monitor.stall == stall
    spec = RunSpec(scenario="paper_static")
    launch = Launch(spec, "r4", "tcp/127.0.0.1:1", None, ROBOTS)
    for verdict in (SUMMARY, None):
        report = report_of(dataclasses.replace(outcome(verdict), stall=monitor.stall), launch)
        assert report.stall == stall
        line = json.loads(encode_report(report))
        assert line["stall"] == {"pusher": "pusher_l", "sim_time_s": 22.3, "reason": why}
        assert decode_report(encode_report(report)) == report
    assert report_of(outcome(SUMMARY), launch).stall is None
