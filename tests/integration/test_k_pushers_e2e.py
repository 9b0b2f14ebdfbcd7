"""Three pushers behind a 2.4 m box (issue 14.5), end to end in lockstep: delivered with 0
collisions and 0 wheel-limit violations, the same recorded payloads in the separate-process and
the composed placement, the same trajectory as the one-process harness, bit for bit, the three
deciding in step when each lost its own perceptions, and a spare taking pusher 2 of 3 over."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from pushwatch.analysis.takeover import takeover
from sim.world import World
from tests.conftest import free_port
from tests.harness.closed_loop import run as harness_run
from tests.integration.runs import figures, recorded_payloads, run, spec_for, wait_until_gone
from tests.integration.test_harness_equals_bus import LOSS_40, truth_states
from tests.integration.test_placements import VOLATILE, placed_run

SCENARIO = "paper_static_3pushers"
PUSHERS = ("pusher_1", "pusher_2", "pusher_3")


def _harness_trajectory(seed: int, faults: str | None) -> tuple[object, list[object]]:
    in_memory: list[object] = []

    def record(world: World) -> None:
        truth = world.truth()
        in_memory.append((truth.tick, [r.pose for r in truth.robots], truth.box))

    return harness_run(SCENARIO, seed, on_tick=record, faults=faults), in_memory


def _bus_trajectory(path: Path, run_id: str) -> list[object]:
    return [(t.header.tick, [r.pose for r in t.robots], t.box) for t in truth_states(path, run_id)]


def test_three_pushers_deliver_alike_in_both_placements_and_the_harness(
    run_id: str, tmp_path: Path
) -> None:
    runs = {
        placement: placed_run(placement, SCENARIO, run_id, tmp_path, seed=0)
        for placement in ("processes", "composed")
    }
    (report_p, keys_p, scenes_p), (report_c, keys_c, scenes_c) = runs["processes"], runs["composed"]
    assert report_p.success is True and report_p.deterministic is True
    assert report_p.obstacle_collisions == 0 and report_p.wheel_limit_violations == 0
    assert figures(report_p, VOLATILE) == figures(report_c, VOLATILE)
    assert sorted(keys_p) == sorted(keys_c)
    assert all(f"agent/{p}/cmd" in keys_p and f"agent/{p}/state" in keys_p for p in PUSHERS)
    different = [key for key in sorted(keys_p) if keys_p[key] != keys_c[key]]
    assert different == [], f"payloads differ on {different}"
    assert scenes_p == scenes_c

    harness, in_memory = _harness_trajectory(0, None)
    on_bus = _bus_trajectory(tmp_path / "processes.mcap", f"{run_id}-processes")
    assert on_bus == in_memory, "the bus run and the harness moved differently"
    assert report_p.ticks == harness.ticks  # type: ignore[attr-defined]
    assert report_p.mean_deviation_m == harness.mean_deviation_m  # type: ignore[attr-defined]


def _modes_by_tick(payloads: dict[str, list[bytes]]) -> dict[int, dict[str, str]]:
    modes: dict[int, dict[str, str]] = defaultdict(dict)
    for pusher in PUSHERS:
        for payload in payloads[f"agent/{pusher}/state"]:
            state = codec.decode(m.AgentState, payload)
            modes[state.header.tick][pusher] = state.mode
    return modes


def test_three_pushers_decide_in_step_under_perception_loss(run_id: str, tmp_path: Path) -> None:
    """40 % of the perceptions lost at each pusher independently: all three decide from the
    newest all three hold (agreement.py), so their modes never part, and the run is the
    harness's, which models the same drops with the bus's fault engine."""
    plan = tmp_path / "loss.toml"
    plan.write_text(LOSS_40)
    recording = tmp_path / "run.mcap"
    spec = spec_for(
        SCENARIO, run_id, f"tcp/127.0.0.1:{free_port()}", seed=3, placement="composed",
        recording_path=str(recording), faults=str(plan),
    )  # fmt: skip
    result = run(spec)
    assert result.returncode == 0, result.stderr[-3000:]
    assert wait_until_gone(run_id) == []
    report = result.summary
    assert report.success is True and report.deterministic is True
    assert report.obstacle_collisions == 0 and report.wheel_limit_violations == 0
    payloads = recorded_payloads(recording, run_id)
    assert any(key.startswith("faults/") for key in payloads)
    modes = _modes_by_tick(payloads)
    apart = [tick for tick, by in modes.items() if len(set(by.values())) > 1]
    assert apart == [], f"the pushers' modes part at ticks {apart[:10]}"
    assert {mode for by in modes.values() for mode in by.values()} > {"stop", "track_forward"}

    harness, in_memory = _harness_trajectory(3, str(plan))
    assert _bus_trajectory(recording, run_id) == in_memory
    assert harness.perception_apart_ticks == 0  # type: ignore[attr-defined]


TEAM_WITH_SPARE = str(Path(__file__).parent / "k_pushers" / "three_and_a_spare.toml")
MIDDLE_KILLED = (
    'description = "pusher_2 of 3 killed at 15 s, for good"\n[[rule]]\nname = "pusher_death"\n'
    'kill = { process = "pusher_2", at_s = 15.0 }\n'
)
GRACE_TICKS = 40  # [roles] grace_s = 4 s at 10 Hz


def test_a_spare_takes_the_middle_pusher_over_and_the_three_reform(
    run_id: str, tmp_path: Path
) -> None:
    """pusher_2 of 3 killed for good: after the grace the spare wins its role, drives round
    and docks between the outer two while they hold, the three re-form and deliver; the same
    payloads in both placements."""
    plan = tmp_path / "middle_killed.toml"
    plan.write_text(MIDDLE_KILLED)
    runs = {
        placement: placed_run(
            placement, TEAM_WITH_SPARE, run_id, tmp_path, seed=0, faults=str(plan)
        )
        for placement in ("processes", "composed")
    }
    (report, keys_p, _), (report_c, keys_c, _) = runs["processes"], runs["composed"]
    assert report.success is True and report.deterministic is True
    assert report.obstacle_collisions == 0 and report.wheel_limit_violations == 0
    assert figures(report, VOLATILE) == figures(report_c, VOLATILE)
    different = [key for key in sorted(keys_p) if keys_p[key] != keys_c.get(key)]
    assert different == [] and sorted(keys_p) == sorted(keys_c), different

    messages = [(key, payload) for key, payloads in keys_p.items() for payload in payloads]
    found = takeover(messages, "pusher_2", "pusher_2", 10, PUSHERS)
    assert found.holder == "spare_1", found
    assert found.loss_tick is not None and found.award_tick is not None, found
    assert GRACE_TICKS < found.award_tick - found.loss_tick <= GRACE_TICKS + 3, found
    assert found.taken_tick == found.award_tick + 1, found
    assert found.at_work_tick is not None and found.reformed_tick is not None, found
    assert found.reformed_tick > found.at_work_tick, found
    # The outer two held while the role was vacant and taken over: wheels 0 from the vacancy
    # (the grace over) to the re-forming; the spare drove meanwhile.
    for outer in ("pusher_1", "pusher_3"):
        held = [codec.decode(m.WheelCommand, p) for p in keys_p[f"agent/{outer}/cmd"]]
        between = [c for c in held if found.award_tick <= c.header.tick < found.reformed_tick]
        assert between and all(c.phi_l_radps == c.phi_r_radps == 0.0 for c in between)
    spare = [codec.decode(m.WheelCommand, p) for p in keys_p["agent/spare_1/cmd"]]
    assert any(c.phi_l_radps > 0.0 for c in spare if c.header.tick < found.at_work_tick)
    # Re-formed, the three decide alike: the outer two from the initial formation state, not
    # their chain of before the hold, and the new one not a tick ahead of them (it holds the
    # tick after it docked, so all three step the same snapshots from the same state).
    docked_first = [c for c in spare if found.at_work_tick < c.header.tick < found.reformed_tick]
    assert docked_first and all(c.phi_l_radps == c.phi_r_radps == 0.0 for c in docked_first)
    modes: dict[int, dict[str, str]] = defaultdict(dict)
    for robot in ("pusher_1", "spare_1", "pusher_3"):
        for payload in keys_p[f"agent/{robot}/state"]:
            state = codec.decode(m.AgentState, payload)
            if state.header.tick > found.reformed_tick:
                modes[state.header.tick][robot] = state.mode
    apart = [tick for tick, by in sorted(modes.items()) if len(set(by.values())) > 1]
    assert modes and apart == [], f"modes apart after re-forming at ticks {apart[:10]}"


# `pushwatch hunt paper_static_3pushers --runs 20` (survivable space, seed 0) found 2 of 20 not
# delivered, each shrunk to one partition of pusher_3 (6.4–9.0 s; 2.4–5.1 s): cut off, it stood
# while the other two pushed on, and when it heard again its off-contact clock held every tick
# it had stood (no box reading while cut off) as driven: "box lost" at once, though its fan saw
# the box, parked for good; the team stalled in track_turn_l and ran to the time limit.
# The same hunt once that was fixed found 2 of 20 breaking drove_without_box (1.20 m), each
# shrunk to one partition of pusher_2, the middle one (26.4–28.9 s; 20.0–21.9 s): the outer
# two pushed on until it was stale (2 s), leaving it ~1 m behind, and heard again it drove
# after the box; no feedback of theirs holds a pusher between. Before the clock's fix it was
# parked instead, and the two delivered the box alone, 0.46 m mean deviation.
# The hunt's plan.toml of each (failures/<case>-…), as it wrote them.
CUT_OFF = (
    'description = "pushwatch hunt case {case}"\nseed_offset = 0\n\n[[rule]]\n'
    'name = "{rule}"\nstart_s = {start}\nend_s = {end}\n'
    'partition = {{ process = "{robot}" }}\n'
)


@pytest.mark.parametrize(
    ("case", "rule", "robot", "start_s", "end_s"),
    [
        (8, "partition2", "pusher_3", 6.4, 9.0),
        (15, "partition2", "pusher_3", 2.4, 5.1),
        (6, "partition1", "pusher_2", 26.4, 28.9),
        (16, "partition2", "pusher_2", 20.0, 21.9),
    ],
)
def test_a_pusher_cut_off_docks_again_when_it_hears_again_and_the_three_deliver(
    case: int, rule: str, robot: str, start_s: float, end_s: float, run_id: str, tmp_path: Path
) -> None:
    plan = tmp_path / "cut.toml"
    plan.write_text(CUT_OFF.format(case=case, rule=rule, robot=robot, start=start_s, end=end_s))
    recording = tmp_path / "run.mcap"
    spec = spec_for(
        SCENARIO, run_id, f"tcp/127.0.0.1:{free_port()}", seed=0, placement="composed",
        recording_path=str(recording), faults=str(plan),
    )  # fmt: skip
    result = run(spec)
    assert wait_until_gone(run_id) == []
    report = result.summary
    assert result.returncode == 0 and report.success is True, (report.reason, report.stall)
    assert report.deterministic is True and report.stall is None
    assert report.obstacle_collisions == 0 and report.wheel_limit_violations == 0
    drove = report.max_drive_without_box_m
    assert drove is not None and drove < 0.3  # the survivable space's bound
    payloads = recorded_payloads(recording, run_id)
    assert any(key.startswith("faults/") for key in payloads)  # the cut happened
    kinds = [codec.decode(m.Event, p).kind for p in payloads.get(f"events/{robot}", [])]
    assert "box_lost" not in kinds, kinds
    assert report.mean_deviation_m is not None and report.mean_deviation_m < 0.05  # all three
