"""Bus-shaped test messages built from the real contract (types, keys, codec, Sequencer)."""

from __future__ import annotations

import io
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from bus_schemas.keys import ROBOTS, RunKeys
from pushwatch.recording.mcap_writer import RecordingWriter

T0_NS = 1_765_500_000_000_000_000  # a wall-clock log time, as the recorder stamps it
TICK_NS = 50_000_000  # 20 Hz control


@dataclass(frozen=True)
class Sent:
    key: str
    payload: bytes
    log_time_ns: int
    publish_time_ns: int


def run_messages(ticks: int, run_id: str = "rec-test") -> list[Sent]:
    """A small run: clock, three poses and three wheel commands per tick, and two events."""
    keys = RunKeys(run_id)
    sequencers: dict[str, Sequencer] = {}

    def header(key: str, sender: str, tick: int) -> m.Header:
        sequencer = sequencers.setdefault(key, Sequencer(sender))
        return sequencer.header(tick, tick * TICK_NS)

    out: list[Sent] = []

    def send(key: str, msg: m.Struct, tick: int) -> None:
        log_time = T0_NS + tick * TICK_NS + len(out) * 1000
        out.append(Sent(key, codec.encode(msg), log_time, tick * TICK_NS))

    for tick in range(ticks):
        clock = m.ClockTick(
            header=header(keys.clock, "sim", tick),
            sim_time_ns=tick * TICK_NS,
            control_period_ns=TICK_NS,
            clock="lockstep",
        )
        send(keys.clock, clock, tick)
        for i, robot in enumerate(ROBOTS):
            pose = m.Pose2(x_m=0.1 * tick + i, y_m=-0.05 * tick, theta_rad=0.001 * tick)
            key = keys.pose(robot)
            send(key, m.RobotPose(header=header(key, "sim", tick), robot=robot, pose=pose), tick)
        for robot in ROBOTS:
            key = keys.command(robot)
            cmd = m.WheelCommand(
                header=header(key, robot, tick),
                robot=robot,
                phi_l_radps=1.0 + 0.01 * tick,
                phi_r_radps=1.0 - 0.01 * tick,
            )
            send(key, cmd, tick)
        if tick in (0, ticks - 1):
            key = keys.events("sim")
            event = m.Event(
                header=header(key, "sim", tick),
                kind="start" if tick == 0 else "end",
                source="sim",
                detail="",
            )
            send(key, event, tick)
    return out


def wheel_command(sequencer: Sequencer, tick: int, robot: str = "pusher_l") -> bytes:
    return codec.encode(
        m.WheelCommand(
            header=sequencer.header(tick, tick * TICK_NS),
            robot=robot,
            phi_l_radps=2.0,
            phi_r_radps=2.5,
        )
    )


def write_messages(writer: RecordingWriter, messages: Iterable[Sent]) -> None:
    for sent in messages:
        writer.write(
            sent.key,
            sent.payload,
            log_time_ns=sent.log_time_ns,
            publish_time_ns=sent.publish_time_ns,
        )


def record(
    path: Path,
    messages: Iterable[Sent],
    *,
    metadata: dict[str, dict[str, str]] | None = None,
    chunk_size: int = 4096,
    finish: bool = True,
) -> None:
    """Write a recording file (small chunks by default, so a test file has several)."""
    with open(path, "wb") as stream:
        writer = RecordingWriter(stream, metadata=metadata or {}, chunk_size=chunk_size)
        write_messages(writer, messages)
        if finish:
            writer.finish()


def record_bytes(messages: Iterable[Sent], *, chunk_size: int = 4096) -> bytes:
    stream = io.BytesIO()
    writer = RecordingWriter(stream, metadata={}, chunk_size=chunk_size)
    write_messages(writer, messages)
    writer.finish()
    return stream.getvalue()
