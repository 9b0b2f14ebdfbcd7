"""A simulator whose physics diverges ends the run with a verdict that says so, and publishes
nothing that is not finite (before: the box pose went out as ``null`` on ``truth/state`` and
the run ended with no verdict, exit 0).

The 1e-300 kg box that did it is refused by the scenario bounds now, so the divergence is
made by hand: the box is given an infinite velocity before a physics step.
"""

from __future__ import annotations

import asyncio
import math

import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import ROBOTS, RunKeys
from bus_schemas.scenario import load
from pushwatch.nodes.simulator import Options, Simulator
from sim.world import World

POKED_AT = 5  # the tick whose physics step is given the infinite velocity


class RecordingBus:
    """What the simulator needs of a bus: puts, recorded; no fault layer."""

    faults = None

    def __init__(self) -> None:
        self.sent: list[tuple[str, bytes]] = []

    def put(self, key: str, payload: bytes) -> None:
        self.sent.append((key, payload))


def simulator(bus: RecordingBus) -> Simulator:
    opts = Options(
        scenario=load("paper_static"),
        keys=RunKeys("diverge"),
        seed=0,
        clock="realtime",  # at a rate that never waits: no agents needed, robots stop
        rate=1e9,
        wait_for=(),
    )
    sim = Simulator(bus, opts)  # type: ignore[arg-type]
    sim.liveness.alive.update(ROBOTS)
    return sim


def published(bus: RecordingBus) -> list[tuple[str, m.Message]]:
    """Every payload decoded with its key's type: raises if anything was not valid."""
    out = []
    for key, payload in bus.sent:
        kind = codec.type_for_key(key)
        assert kind is not None
        out.append((key, codec.decode(kind, payload)))
    return out


def test_world_reports_a_body_that_left_the_numbers() -> None:
    world = World(load("paper_static"), seed=0)
    assert world.divergence() is None
    world._box_body.velocity = (math.inf, 0.0)
    world.advance()
    assert world.divergence() == "the box's position is (nan, nan)"


def test_diverged_physics_ends_the_run_with_a_verdict(monkeypatch: pytest.MonkeyPatch) -> None:
    bus = RecordingBus()
    sim = simulator(bus)
    advance = sim.world.advance

    def poked_advance() -> None:
        if sim.world.tick == POKED_AT:
            sim.world._box_body.velocity = (math.inf, 0.0)
        advance()

    monkeypatch.setattr(sim.world, "advance", poked_advance)
    summary = asyncio.run(sim.run())

    assert not summary.success
    assert summary.reason == (
        f"physics diverged at tick {POKED_AT + 1}: the box's position is (nan, nan)"
    )
    assert summary.ticks == POKED_AT + 1
    # The verdict itself is publishable: the final distance is the last one published.
    assert summary.final_distance_m == pytest.approx(math.hypot(5.0, 15.0))
    assert codec.decode(m.RunSummary, codec.encode(summary)) == summary
    messages = published(bus)
    truths = [msg for key, msg in messages if key == sim.keys.truth]
    assert [t.header.tick for t in truths] == list(range(POKED_AT + 1))  # none of the NaN tick
    assert all(b"null" not in payload for _, payload in bus.sent)


def test_a_reading_no_receiver_would_accept_ends_the_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """The backstop: whatever else would be refused at encode ends the run, with nothing of
    that tick published (the sensors leave in one burst, encoded first)."""
    bus = RecordingBus()
    sim = simulator(bus)
    lidar = sim.world.lidar

    def broken_lidar(robot: str, header: m.Header) -> m.LidarScan:
        scan = lidar(robot, header)
        if header.tick < POKED_AT:
            return scan
        return m.LidarScan(
            header=scan.header,
            robot=scan.robot,
            angle_min_rad=scan.angle_min_rad,
            angle_increment_rad=scan.angle_increment_rad,
            range_max_m=scan.range_max_m,
            ranges_m=[math.nan, *scan.ranges_m[1:]],
        )

    monkeypatch.setattr(sim.world, "lidar", broken_lidar)
    summary = asyncio.run(sim.run())

    assert not summary.success
    assert summary.reason.startswith(f"tick {POKED_AT} could not be published: ")
    assert "LidarScan `$.ranges_m[0]`: not a finite number (NaN or inf)" in summary.reason
    ticks = {msg.header.tick for _, msg in published(bus) if not isinstance(msg, m.Event)}
    assert ticks == set(range(POKED_AT))
