"""Disturbed worlds over the bus (lockstep, composed: one interpreter, a few seconds a run):
each shipped disturbance scenario delivers the box safely, and the recording lets an analyst
see the disturbance (truth/disturbance, events/sim, faults/sim); a fault plan's pushes reach
the world at their tick and replay exactly."""

from __future__ import annotations

from pathlib import Path

import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.scenario import load
from pushwatch.analysis.resim import read_recording, resimulate
from tests.integration.runs import pushwatch, recorded_payloads, run, spec_for, wait_until_gone

DISTURBED = [
    "paper_static_rough",
    "paper_static_heavy",
    "paper_static_pushed",
    "paper_static_slip",
    "paper_dynamic_disturbed",
]


def disturbances(payloads: dict[str, list[bytes]]) -> list[m.Disturbance]:
    return [codec.decode(m.Disturbance, p) for p in payloads.get("truth/disturbance", [])]


def events(payloads: dict[str, list[bytes]], key: str, kind: str) -> list[m.Event]:
    decoded = [codec.decode(m.Event, p) for p in payloads.get(key, [])]
    return [e for e in decoded if e.kind == kind]


@pytest.mark.parametrize("scenario", DISTURBED)
def test_a_disturbed_scenario_delivers_and_its_disturbance_is_recorded(
    scenario: str, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    recording = tmp_path / "run.mcap"
    spec = spec_for(
        scenario, run_id, endpoint, placement="composed", seed=1, recording_path=str(recording)
    )
    result = run(spec)
    assert wait_until_gone(run_id) == []
    assert result.returncode == 0, result.stderr[-3000:]
    report = result.summary
    assert report.success is True, report
    assert report.obstacle_collisions == 0 and report.wheel_limit_violations == 0

    sc = load(scenario)
    payloads = recorded_payloads(recording, run_id)
    recorded = disturbances(payloads)
    assert recorded and recorded[0].header.tick == 0  # the run's disturbances from the start
    first = recorded[0]
    draws = sc.disturbances.box
    if draws.mass_kg is not None:
        assert draws.mass_kg[0] <= first.box_mass_kg <= draws.mass_kg[1]
        assert first.box_mass_kg != sc.box.mass_kg
    wheels = sc.disturbances.wheels
    scales = {r.name: (r.wheel_scale_l, r.wheel_scale_r) for r in first.robots}
    assert (wheels.scale_sigma > 0) == any(s != (1.0, 1.0) for s in scales.values())
    pushes = [p for d in recorded for p in d.pushes]
    assert len(pushes) == len(sc.disturbances.push)
    pushed_at = sorted(e.header.tick for e in events(payloads, "events/sim", "push"))
    assert pushed_at == [d.header.tick for d in recorded if d.pushes]
    if any(r.ground_mu is not None for r in sc.floor):
        mus = {round(d.box_ground_mu, 6) for d in recorded}
        assert len(mus) > 1, "the box crossed a region of its own friction"


def test_a_fault_plan_push_reaches_the_world_at_its_tick_and_replays_exactly(
    run_id: str, endpoint: str, tmp_path: Path
) -> None:
    recording = tmp_path / "run.mcap"
    spec = spec_for(
        "paper_static", run_id, endpoint, faults="box_shoved", recording_path=str(recording)
    )  # the default placement: the simulator is its own process and reads the plan itself
    result = run(spec)
    assert wait_until_gone(run_id) == []
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.summary.success is True and result.summary.obstacle_collisions == 0

    payloads = recorded_payloads(recording, run_id)
    faults = events(payloads, "faults/sim", "fault_push")
    assert [(e.header.tick, e.detail.split(":")[0]) for e in faults] == [
        (80, "shove_left"),
        (200, "lean_right"),
    ]
    recorded = {d.header.tick: d for d in disturbances(payloads)}
    assert [p.source for p in recorded[80].pushes] == ["shove_left"]
    (lean,) = recorded[200].pushes
    assert lean.duration_s == pytest.approx(1.0)
    assert abs(complex(lean.impulse_x_ns, lean.impulse_y_ns)) == pytest.approx(20.0)
    assert sorted(recorded) == [0, 80, 200]  # nothing else changes in paper_static

    replayed = resimulate(read_recording(recording, None))  # the plan's pushes come along
    assert replayed.identical, replayed


def test_a_push_rule_that_does_not_fit_the_scenario_is_refused_before_anything_starts(
    tmp_path: Path,
) -> None:
    plan = tmp_path / "plan.toml"
    plan.write_text('[[rule]]\nname = "wild"\npush = { at_s = 2.0, impulse_ns = 6.0, y_m = 3.0 }\n')
    result = pushwatch("run", "paper_static", f"--faults={plan}", "--no-record", "--no-progress")
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"pushwatch run: {plan}: `$.rule[0].push` acts at (0, 3)")
    assert line.endswith("(scenario paper_static)")
