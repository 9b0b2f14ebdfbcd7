"""What one `pushwatch run` reports: the :class:`RunReport`, and its one JSON line.

`pushwatch run --json` prints the report as the last line of stdout (:func:`encode_report`);
the sweep, the tests and the benchmarks read it back with one decoder (:func:`decode_report`,
:func:`last_report`). The line stays backward compatible: keys are only ever added, and a
reader ignores keys it does not know, so older and newer lines both decode. The keys promised
to `--json` users (README) are required; the others have defaults, for lines that lack them.
Standard library and msgspec only.
"""

from __future__ import annotations

import msgspec

from pushwatch.launch.spec import Clock


class ReportError(ValueError):
    """Output that holds no run report; the message says why."""


class UnplannedExit(msgspec.Struct, frozen=True, kw_only=True):
    """A process of the run that ended when no fault plan said so (killed from outside, crashed)."""

    process: str
    signal: str | None  # the signal that ended it ("SIGKILL"), None if it exited by itself
    exit_code: int | None  # its exit code, None if a signal ended it
    sim_time_s: float  # the simulated time the run had reached when the launcher saw the exit
    restarted: bool  # started again (--restart on-failure), or the run ended there
    # Wall time from the exit seen to the new process publishing on the bus again; None if it
    # was not restarted, or the run ended before it spoke.
    rejoin_s: float | None = None

    def __str__(self) -> str:
        """One line for the summary table: ``pusher_l SIGKILL at sim 8.5 s: restarted, back
        after 0.56 s``."""
        how = self.signal or f"exit {self.exit_code}"
        what = "not restarted"
        if self.restarted:
            what = "restarted, " + (
                "not back" if self.rejoin_s is None else f"back after {self.rejoin_s:.2f} s"
            )
        return f"{self.process} {how} at sim {self.sim_time_s:.1f} s: {what}"


class Stall(msgspec.Struct, frozen=True, kw_only=True):
    """The formation's progress watchdog stopped the team for good (mode ``stalled``): the
    first ``formation_stalled`` event of the run (each pusher sends one; the earliest)."""

    pusher: str  # the pusher whose event came first
    sim_time_s: float  # the simulated time of that event
    reason: str  # the watchdog's reason, as the pusher's state says it

    def __str__(self) -> str:
        """One line for the summary: ``at sim 22.3 s (pusher_l): avoid_turn_r: no progress``."""
        return f"at sim {self.sim_time_s:.1f} s ({self.pusher}): {self.reason}"


class TeamReport(msgspec.Struct, frozen=True, kw_only=True):
    """One team's verdict and figures in a run of several teams (a scenario's ``[[teams]]``),
    as the simulator said them on the team's summary key."""

    team: str
    success: bool  # its box reached its truck
    reason: str
    sim_time_s: float  # when it was delivered, else the run's end
    final_distance_m: float
    mean_deviation_m: float
    max_deviation_m: float
    min_clearance_m: float | None  # its box's smallest gap to an obstacle; None: none
    # Contacts of its box or robots with an obstacle or another team's body.
    collisions: int
    wheel_limit_violations: int

    def __str__(self) -> str:
        """One line for the summary: ``a: DELIVERED at 45.1 s, deviation mean 0.9 mm ...``."""
        verdict = f"DELIVERED at {self.sim_time_s:.1f} s" if self.success else "NOT delivered"
        gap = (
            ""
            if self.min_clearance_m is None
            else f", clearance {self.min_clearance_m * 100:.1f} cm"
        )
        return (
            f"{verdict}, {self.final_distance_m:.2f} m from its truck, deviation mean "
            f"{self.mean_deviation_m * 1000:.1f} mm, max {self.max_deviation_m * 1000:.1f} mm"
            f"{gap}, {self.collisions} collisions, {self.wheel_limit_violations} wheel-limit "
            "violations"
        )


class RunReport(msgspec.Struct, frozen=True, kw_only=True):
    """The figures of one run, in the order `--json` prints them."""

    # The simulator's verdict. Without one (a process died, Ctrl-C) the run failed: ``reason``
    # says why, the figures are zero or None, and seed, clock and scenario are as asked.
    success: bool
    reason: str
    sim_time_s: float
    wall_time_s: float  # launcher start to end, start-up included
    final_distance_m: float | None
    mean_deviation_m: float | None
    max_deviation_m: float | None
    obstacle_collisions: int
    wheel_limit_violations: int
    seed: int
    clock: Clock
    scenario: str  # the scenario's name (with a verdict), else as asked (a name or a file)
    ticks: int | None = None  # None: no verdict
    deterministic: bool | None = None  # lockstep without a tripped deadline; None: no verdict
    run_id: str
    # The launcher's own measurements.
    real_time_factor: float | None = None  # sim seconds per wall second of stepping
    ticks_per_s: float | None = None
    stepping_s: float | None = None  # tick 0 to the verdict
    startup_s: float | None = None  # launcher start to tick 0: interpreters, imports, sessions
    peak_rss_mb: dict[str, float | None] = msgspec.field(default_factory=dict)  # per process
    cpu_s: dict[str, float | None] = msgspec.field(default_factory=dict)  # per process, all lives
    rejected_messages: dict[str, int] = msgspec.field(default_factory=dict)  # per process
    recording: str | None = None  # the MCAP file written, None without the recorder
    # Why the recording stopped before the run's end (a write failed, e.g. a full disk: the file is
    # left readable up to its last complete chunk), None if it did not; `pushwatch run` exits 3.
    recording_error: str | None = None
    # Every process that ended unplanned, in order, and whether it was started again.
    unplanned_exits: list[UnplannedExit] = msgspec.field(default_factory=list)
    # The simulator's safety figures beside the collisions (sim/metrics.py): the box's smallest
    # gap to any obstacle over the run (None without obstacles or without a verdict), and the
    # longest distance a pusher drove while away from the box.
    min_clearance_m: float | None = None
    max_drive_without_box_m: float | None = None
    # Why and when the formation stopped for good, if it did (heard on the pushers' events,
    # also without a verdict); None: it never stalled.
    stall: Stall | None = None
    # A run of several teams: each team's verdict and figures, in the scenario's order (the
    # figures above are theirs together: the worst of each, the sums of the counts); empty
    # for a scenario of one team.
    teams: list[TeamReport] = msgspec.field(default_factory=list)


_encoder = msgspec.json.Encoder()
_decoder = msgspec.json.Decoder(RunReport)


def encode_report(report: RunReport) -> str:
    """One line, spaced as ``json.dumps`` spaces it (``{"success": true, ...}``)."""
    return msgspec.json.format(_encoder.encode(report), indent=0).decode()


def decode_report(line: str | bytes) -> RunReport:
    try:
        return _decoder.decode(line)
    except msgspec.DecodeError as err:  # ValidationError included
        raise ReportError(f"not a run report: {err}") from None


def last_report(stdout: str | bytes) -> RunReport:
    """The report `pushwatch run --json` printed as the last non-blank line of its stdout."""
    text = stdout.decode(errors="replace") if isinstance(stdout, bytes) else stdout
    lines = [line for line in text.splitlines() if line.strip()]
    if not lines:
        raise ReportError("no output, so no run report")
    return decode_report(lines[-1])


__all__ = [
    "ReportError",
    "RunReport",
    "Stall",
    "TeamReport",
    "UnplannedExit",
    "decode_report",
    "encode_report",
    "last_report",
]
