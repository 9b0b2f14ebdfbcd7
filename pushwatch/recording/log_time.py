"""A recording's log time: the simulation clock, laid on the wall clock at the run's start.

MCAP's ``log_time`` is when a message was recorded, and it is the time Foxglove plays by. The
recorder gives it on the *simulation* clock (as ``ros2 bag record --use-sim-time`` does):
``log_time = origin + the simulation time the run had reached when the message arrived``, where
``origin`` is the wall time of simulation time 0 as the recorder first saw the run. So a
lockstep run (45 simulated seconds in about a second) plays in Foxglove at 1× simulated time,
every message of a tick at one instant, and a realtime run (simulation time ≈ the wall clock ×
its rate) at what it was; ``pushwatch info`` rates are per simulated second; two runs of the
same scenario and seed have the same log times but for ``origin``. ``publish_time`` keeps the
wall clock at which the recorder received the message — the only wall time a message has (the
sender's header stamp is simulation time and stays in the payload) — for latency figures.

The time the run has reached is the highest header stamp seen so far (the sender's
``header.stamp_ns``: the simulation time of the tick it belongs to). The simulator publishes a
tick's readings first, so the tick's messages all get its time; a message that arrives late (a
command of tick k after the readings of k+1, in realtime) gets the time it arrived, and one
without a stamp (a payload that is not ours) the time reached. Log time never goes back, so the
file's order is the arrival order and its chunks do not overlap in time. A stamp more than
:data:`MAX_LEAP_NS` ahead of the time reached is not believed (a forged or broken header must
not move the rest of the recording into the future); the first stamp sets the origin, so a
recorder that joins a run late starts at the run's time. Before any stamp, log time is the wall
clock.

The :data:`TIME_METADATA` record says which clock the file's log time is on; files without it
(older ones) have the receive wall time as log time and the header stamp as publish time.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = [
    "LOG_TIME_RECEIVE",
    "LOG_TIME_SIMULATION",
    "MAX_LEAP_NS",
    "TIME_METADATA",
    "SimLogClock",
    "log_time_kind",
]

TIME_METADATA = "pushwatch.time"
LOG_TIME_SIMULATION = "simulation"
LOG_TIME_RECEIVE = "receive"  # older files: the wall clock at which the recorder received it
# Ticks are at most a second apart (control rates of 1 Hz and up), and a recorder that joins
# late takes its origin from the first stamp it sees; a minute ahead is no honest stamp.
MAX_LEAP_NS = 60_000_000_000


class SimLogClock:
    """The log time of each message as it arrives (see the module's docstring). Pure: the
    caller passes the wall time. Not thread-safe (the recorder calls it under its lock)."""

    __slots__ = ("origin_ns", "sim_ns")

    def __init__(self) -> None:
        self.origin_ns: int | None = None  # the wall time of simulation time 0, once known
        self.sim_ns = 0  # the simulation time reached

    def log_time(self, stamp_ns: int | None, wall_ns: int) -> int:
        """The log time of a message with header stamp ``stamp_ns`` (None: it has none)
        received at ``wall_ns``."""
        origin = self.origin_ns
        if stamp_ns is None:
            return wall_ns if origin is None else origin + self.sim_ns
        if origin is None:
            origin = self.origin_ns = max(0, wall_ns - stamp_ns)
            self.sim_ns = stamp_ns
        elif self.sim_ns < stamp_ns <= self.sim_ns + MAX_LEAP_NS:
            self.sim_ns = stamp_ns
        return origin + self.sim_ns

    def metadata(self, clock: str) -> dict[str, str]:
        """The :data:`TIME_METADATA` record: log time's clock, its origin, the run's clock."""
        return {
            "log_time": LOG_TIME_SIMULATION,
            "origin_ns": str(self.origin_ns if self.origin_ns is not None else 0),
            "publish_time": "receive wall time",
            "clock": clock,
        }


def log_time_kind(metadata: Mapping[str, Mapping[str, str]]) -> str:
    """Which clock a file's log time is on: :data:`LOG_TIME_SIMULATION` or, for files
    written before (no :data:`TIME_METADATA` record), :data:`LOG_TIME_RECEIVE`."""
    return metadata.get(TIME_METADATA, {}).get("log_time", LOG_TIME_RECEIVE)
