"""The one-process harness and the product run the same strategy: the same trajectory, tick by
tick, bit for bit.

Both call the same tick functions (agents.strategy.pusher_tick / watcher_tick) on the same
inputs — the harness hands them over in memory, the product over Zenoh as JSON, which carries
every float exactly — so the world they drive must move identically. This is what makes the
harness a fair baseline for every speed figure (benchmarks/bench_run.py).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from sim.world import World
from tests.harness.closed_loop import run as harness_run
from tests.integration.runs import recorded_payloads, run, spec_for, wait_until_gone


def truth_states(path: Path, run_id: str) -> list[m.GroundTruth]:
    found = [
        codec.decode(m.GroundTruth, payload)
        for payload in recorded_payloads(path, run_id).get("truth/state", [])
    ]
    return sorted(found, key=lambda t: t.header.tick)


# Each pusher loses its own 40 % of the perceptions (a draw per link): the harness asks the
# bus's own fault engine which, and models what each pusher holds and announces.
LOSS_40 = (
    '[[rule]]\nname = "perception_loss"\nkeys = ["agent/watcher/perception"]\n'
    "drop = { probability = 0.4 }\n"
)


# The partner states late by 3 +- 1 ticks (the hunt's world 396): the harness holds them as the
# runtime does, and each pusher steps the snapshots it holds (agents/strategy/snapshots.py).
STATE_DELAY = (
    '[[rule]]\nname = "delay1"\nkeys = ["agent/*/state"]\nstart_s = 0.0\nend_s = 30.0\n'
    "delay = { ticks = 3, jitter_ticks = 1 }\n"
)
DELAY_WORLD = str(Path(__file__).parent / "hunt_worlds" / "delay_beside.toml")


@pytest.mark.parametrize(
    ("scenario", "seed", "plan"),
    [
        ("paper_static", 0, None),
        ("noisy_static", 1, None),
        ("paper_dynamic", 9, LOSS_40),
        (DELAY_WORLD, 1, STATE_DELAY),
    ],
)
def test_harness_and_bus_run_give_the_same_trajectory(
    scenario: str, seed: int, plan: str | None, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    recording = tmp_path / "run.mcap"
    faults = None
    if plan is not None:
        faults = tmp_path / "plan.toml"
        faults.write_text(plan)
    result = run(
        spec_for(
            scenario, run_id, endpoint, seed=seed, recording_path=str(recording),
            faults=None if faults is None else str(faults),
        )
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert wait_until_gone(run_id) == []
    on_bus = truth_states(recording, run_id)

    in_memory: list[tuple[int, list[m.Pose2], m.Pose2]] = []

    def record(world: World) -> None:
        truth = world.truth()
        in_memory.append((truth.tick, [r.pose for r in truth.robots], truth.box))

    harness = harness_run(
        scenario, seed, on_tick=record, faults=None if faults is None else str(faults)
    )

    assert [t.header.tick for t in on_bus] == [tick for tick, _, _ in in_memory]
    for truth, (tick, robots, box) in zip(on_bus, in_memory, strict=True):
        assert truth.box == box, f"tick {tick}: the box moved differently"
        assert [r.pose for r in truth.robots] == robots, f"tick {tick}: a robot moved differently"
    report = result.summary
    assert report.ticks == harness.ticks
    assert report.mean_deviation_m == harness.mean_deviation_m
    assert report.success is harness.success is True
