"""What validating at encode costs: ``codec.encode`` against the bare msgspec encoder it wraps.

Every message of every tick is encoded, so the check sits on the hot path. The messages are
real: the simulator's sensor readings and ground truth of ``paper_static`` after 3 s of
pushing (the lidar sees the obstacle), stamped as the simulator stamps them. Per message type
and for one simulator tick (3 poses, lidar, target, 2 box fans, clock, ground truth):

* ``bare``: ``msgspec.json.Encoder().encode``, which is what ``codec.encode`` was;
* ``null scan``: bare + ``b"null" in payload``: catches NaN/inf only (msgspec writes them as
  ``null`` and no message field is optional), not out-of-bound numbers; for comparison;
* ``validated``: ``codec.encode``: bare + the type's own validating decoder on the payload.

Best of ``--repeat`` rounds of ``--number`` calls each, the variants taking turns within a
round (the machine is shared: compare the columns of one run, not runs of different hours).

    .venv/bin/python benchmarks/bench_encode.py [--number N] [--repeat R]
"""

from __future__ import annotations

import argparse
import sys
import timeit
from collections.abc import Callable
from pathlib import Path

import msgspec

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bus_schemas import codec  # noqa: E402
from bus_schemas import messages as m  # noqa: E402
from bus_schemas.keys import PUSHERS, ROBOTS, WATCHER  # noqa: E402
from bus_schemas.scenario import load  # noqa: E402
from sim.world import World  # noqa: E402

TICK_MS = 3.4  # a distributed lockstep tick on this machine (README, Speed)

_BARE = msgspec.json.Encoder()


def bare(msg: m.Struct) -> bytes:
    return _BARE.encode(msg)


def null_scan(msg: m.Struct) -> bytes:
    payload = _BARE.encode(msg)
    if b"null" in payload:
        raise ValueError("not finite")
    return payload


VARIANTS: dict[str, Callable[[m.Struct], bytes]] = {
    "bare": bare,
    "null scan": null_scan,
    "validated": codec.encode,
}


def one_tick() -> list[m.Message]:
    """The simulator's messages of one tick, 3 s into paper_static with both pushers pushing."""
    world = World(load("paper_static"), seed=0)
    for pusher in PUSHERS:
        world.set_wheels(pusher, 8.0, 8.0)
    world.set_wheels(WATCHER, 8.0, 8.0)
    for _ in range(30):
        world.advance()
    tick, stamp = world.tick, world.sim_time_ns
    header = m.Header(sender="sim", seq=tick, tick=tick, stamp_ns=stamp)
    truth = world.truth()
    msgs: list[m.Message] = [world.robot_pose(robot, header) for robot in ROBOTS]
    msgs += [world.lidar(WATCHER, header), world.target(WATCHER, header)]
    msgs += [world.box_sensing(robot, header) for robot in PUSHERS]
    msgs.append(
        m.ClockTick(
            header=header,
            sim_time_ns=stamp,
            control_period_ns=world.control_period_ns,
            clock="lockstep",
        )
    )
    msgs.append(
        m.GroundTruth(
            header=header,
            sim_time_ns=stamp,
            box=truth.box,
            truck=truth.truck,
            robots=truth.robots,
            deviation_m=0.0012345678901234,
            distance_to_goal_m=world.distance_to_goal_m(),
        )
    )
    return msgs


def best_us(calls: dict[str, Callable[[], object]], number: int, repeat: int) -> dict[str, float]:
    """The best time per call of each, the variants taking turns (a load that comes and goes
    on a shared machine then hits them alike)."""
    best = dict.fromkeys(calls, float("inf"))
    for _ in range(repeat):
        for name, call in calls.items():
            best[name] = min(best[name], timeit.timeit(call, number=number) / number * 1e6)
    return best


def per_message(encode: Callable[[m.Struct], bytes], msg: m.Struct) -> Callable[[], object]:
    return lambda: encode(msg)


def per_tick(encode: Callable[[m.Struct], bytes], msgs: list[m.Message]) -> Callable[[], object]:
    return lambda: [encode(msg) for msg in msgs]


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--number", type=int, default=5000)
    parser.add_argument("--repeat", type=int, default=30)
    args = parser.parse_args()
    msgs = one_tick()
    lidar = next(msg for msg in msgs if isinstance(msg, m.LidarScan))
    truth = next(msg for msg in msgs if isinstance(msg, m.GroundTruth))
    assert any(r < lidar.range_max_m for r in lidar.ranges_m), "the lidar should see the obstacle"
    rows: list[tuple[str, int, dict[str, float]]] = []
    for name, sample in (("LidarScan", lidar), ("GroundTruth", truth)):
        calls = {variant: per_message(encode, sample) for variant, encode in VARIANTS.items()}
        rows.append((name, len(bare(sample)), best_us(calls, args.number, args.repeat)))
    calls = {variant: per_tick(encode, msgs) for variant, encode in VARIANTS.items()}
    tick_times = best_us(calls, args.number // 10, args.repeat)
    rows.append((f"one tick ({len(msgs)} msgs)", sum(len(bare(x)) for x in msgs), tick_times))
    print(f"{'µs per call (best of ' + str(args.repeat) + ')':30s}{'bytes':>7s}", end="")
    for variant in VARIANTS:
        print(f"{variant:>12s}", end="")
    print(f"{'validated − bare':>18s}")
    for name, size, times in rows:
        print(f"{name:30s}{size:7d}", end="")
        for variant in VARIANTS:
            print(f"{times[variant]:12.2f}", end="")
        extra = times["validated"] - times["bare"]
        print(f"{extra:12.2f} (×{times['validated'] / times['bare']:.1f})")
    extra_tick = tick_times["validated"] - tick_times["bare"]
    print(
        f"validation adds {extra_tick:.1f} µs to the simulator's tick: "
        f"{100 * extra_tick / (TICK_MS * 1000):.2f} % of a {TICK_MS} ms distributed tick"
    )


if __name__ == "__main__":
    main()
