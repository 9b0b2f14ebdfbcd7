"""Recorder write throughput: pushwatch's RecordingWriter against the raw ``mcap.writer.Writer``.

Both write the same pre-encoded bus messages (real bus_schemas types, ~200-byte JSON) into a
file with the same chunk size and zstd compression, and both finish the file (summary, indexes).
The raw writer is given its channels and schemas up front, so it measures the library's own
per-message cost; ours also resolves key -> channel per message, as the recorder does.

This script imports ``mcap`` directly: the baseline *is* the library (pushwatch code goes through
pushwatch.recording's mcap_* modules only).

    .venv/bin/python benchmarks/bench_recording_io.py [--messages N] [--repeat R]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from mcap.writer import CompressionType, Writer

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from bus_schemas.keys import PUSHERS, ROBOTS, RunKeys
from pushwatch.recording.mcap_writer import (
    DEFAULT_CHUNK_SIZE,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    RecordingWriter,
)

Message = tuple[str, bytes, int, int]  # key, payload, log time, publish time
RATE_TARGET = 200_000
RATIO_TARGET = 0.65


def bus_messages(count: int) -> list[Message]:
    """A tick-shaped mix of small messages: poses, wheel commands and agent states."""
    keys = RunKeys("bench")
    sequencers = {key: Sequencer(key.split("/")[-2]) for key in _small_keys(keys)}
    out: list[Message] = []
    tick = 0
    while len(out) < count:
        stamp = tick * 50_000_000
        for key, sequencer in sequencers.items():
            robot = key.split("/")[-2]
            header = sequencer.header(tick, stamp)
            pose = m.Pose2(x_m=math.sin(tick * 1e-3), y_m=15.0 - tick / 3, theta_rad=math.cos(tick))
            msg: m.Struct
            if key.endswith("/pose"):
                msg = m.RobotPose(header=header, robot=robot, pose=pose)
            elif key.endswith("/cmd"):
                msg = m.WheelCommand(
                    header=header, robot=robot, phi_l_radps=math.pi - tick / 7, phi_r_radps=math.e
                )
            else:
                msg = m.AgentState(
                    header=header,
                    robot=robot,
                    pose=pose,
                    pose_tick=tick,
                    mode="push",
                    perception_tick=tick - 1,
                )
            log_time = 1_700_000_000_000_000_000 + len(out) * 5_000
            out.append((key, codec.encode(msg), log_time, stamp))
        tick += 1
    return out[:count]


def _small_keys(keys: RunKeys) -> list[str]:
    return (
        [keys.pose(robot) for robot in ROBOTS]
        + [keys.command(robot) for robot in ROBOTS]
        + [keys.state(robot) for robot in PUSHERS]
    )


def write_raw(path: Path, messages: list[Message], chunk_size: int) -> None:
    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        writer.start()
        channel_ids: dict[str, int] = {}
        schema_ids: dict[str, int] = {}
        for key, _, _, _ in messages:
            if key in channel_ids:
                continue
            kind = codec.type_for_key(key)
            assert kind is not None
            name = codec.schema_name(kind)
            if name not in schema_ids:
                schema_ids[name] = writer.register_schema(
                    name, SCHEMA_ENCODING, codec.json_schema_bytes(kind)
                )
            channel_ids[key] = writer.register_channel(key, MESSAGE_ENCODING, schema_ids[name])
        add = writer.add_message
        for key, payload, log_time, publish_time in messages:
            add(channel_ids[key], log_time, payload, publish_time)
        writer.finish()  # type: ignore[no-untyped-call]


def write_ours(path: Path, messages: list[Message], chunk_size: int) -> None:
    with open(path, "wb") as stream:
        writer = RecordingWriter(stream, metadata={"run": {"id": "bench"}}, chunk_size=chunk_size)
        write = writer.write
        for key, payload, log_time, publish_time in messages:
            write(key, payload, log_time_ns=log_time, publish_time_ns=publish_time)
        writer.finish()


def rates(
    fn: Callable[[Path, list[Message], int], None],
    path: Path,
    messages: list[Message],
    chunk_size: int,
    repeat: int,
) -> tuple[list[float], int]:
    out = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn(path, messages, chunk_size)
        out.append(len(messages) / (time.perf_counter() - start))
    return out, path.stat().st_size


def typical_run_rate() -> float:
    """Bytes per second of a realtime run at 20 Hz with the default sensors (72 lidar rays)."""
    keys = RunKeys("typical")
    h = Sequencer("sim").header(100, 5_000_000_000)
    pose = m.Pose2(x_m=1.2345678, y_m=4.5678901, theta_rad=0.7853981)
    point = m.Point(x_m=1.6123456, y_m=5.0123456)
    per_tick = [
        m.ClockTick(
            header=h, sim_time_ns=5_000_000_000, control_period_ns=50_000_000, clock="realtime"
        ),
        m.LidarScan(
            header=h,
            robot="watcher",
            angle_min_rad=-3.1415926,
            angle_increment_rad=0.0872664,
            range_max_m=8.0,
            ranges_m=[3.4567891] * 72,
        ),
        m.TargetSighting(
            header=h, robot="watcher", visible=True, range_m=12.3456, bearing_rad=0.1234
        ),
        m.Perception(
            header=h,
            destination_valid=True,
            destination=point,
            destination_vx_mps=0.0,
            destination_vy_mps=0.0,
            obstacle_points=(point,) * 40,
            map_resolution_m=0.05,
        ),
        m.GroundTruth(
            header=h,
            sim_time_ns=5_000_000_000,
            box=pose,
            truck=pose,
            robots=[m.RobotTruth(name=r, pose=pose, box_contact=True) for r in ROBOTS],
            deviation_m=0.0213456,
            distance_to_goal_m=10.123456,
        ),
    ]
    for robot in ROBOTS:
        per_tick.append(m.RobotPose(header=h, robot=robot, pose=pose))
        per_tick.append(
            m.WheelCommand(header=h, robot=robot, phi_l_radps=3.1415926, phi_r_radps=2.7182818)
        )
    for robot in PUSHERS:
        per_tick.append(
            m.BoxSensing(
                header=h,
                robot=robot,
                angle_min_rad=-0.5,
                angle_increment_rad=0.25,
                range_max_m=1.0,
                ranges_m=[0.0123456] * 5,
                in_contact=True,
            )
        )
        per_tick.append(
            m.AgentState(
                header=h, robot=robot, pose=pose, pose_tick=100, mode="push", perception_tick=99
            )
        )
    del keys
    return 20.0 * sum(len(codec.encode(msg)) + 31 for msg in per_tick)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=300_000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE)
    args = parser.parse_args()
    messages = bus_messages(args.messages)
    mean_payload = statistics.fmean(len(p) for _, p, _, _ in messages)
    with tempfile.TemporaryDirectory() as tmp:
        raw, raw_size = rates(
            write_raw, Path(tmp, "raw.mcap"), messages, args.chunk_size, args.repeat
        )
        ours, our_size = rates(
            write_ours, Path(tmp, "ours.mcap"), messages, args.chunk_size, args.repeat
        )
    ratio = statistics.median(ours) / statistics.median(raw)
    print(
        f"{len(messages)} messages, mean payload {mean_payload:.0f} B, chunk {args.chunk_size} B, "
        f"zstd, best/median of {args.repeat}, {os.cpu_count()} CPUs"
    )
    print(f"{'writer':<24}{'best msg/s':>12}{'median msg/s':>14}{'file MB':>10}")
    for name, runs, size in (
        ("mcap.writer.Writer", raw, raw_size),
        ("RecordingWriter", ours, our_size),
    ):
        print(f"{name:<24}{max(runs):>12,.0f}{statistics.median(runs):>14,.0f}{size / 1e6:>10.2f}")
    verdict = "ok" if statistics.median(ours) >= RATE_TARGET and ratio >= RATIO_TARGET else "MISSED"
    print(
        f"ours / raw (median): {ratio:.2f}x  (targets: >= {RATE_TARGET:,} msg/s and >= "
        f"{RATIO_TARGET:.0%} of raw): {verdict}"
    )
    typical = typical_run_rate()
    print(
        f"typical realtime run: ~{typical / 1e3:.0f} kB/s uncompressed, so one chunk of "
        f"{args.chunk_size // 1024} KiB holds ~{args.chunk_size / typical:.1f} s "
        f"(the writer also closes a chunk after 1 s of log time)"
    )


if __name__ == "__main__":
    main()
