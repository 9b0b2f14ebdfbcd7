"""Warm workers: runs back to back in one process, and nothing of one run reaches the next."""

from __future__ import annotations

from pathlib import Path

from bus_schemas.scenario import resolve
from pushwatch.launch.report import last_report
from pushwatch.launch.spec import RunSpec
from pushwatch.launch.workers import WarmPool
from tests.conftest import free_port
from tests.integration.runs import recorded_payloads
from tests.integration.runs import run as fresh_run


def spec(scenario: str, seed: int, run_id: str, **fields: object) -> RunSpec:
    return RunSpec(
        scenario=scenario, seed=seed, placement="composed", run_id=run_id,
        listen=f"tcp/127.0.0.1:{free_port()}", progress=False, json_report=True,
        **fields,  # type: ignore[arg-type]
    )  # fmt: skip


def test_a_run_after_50_others_records_what_a_fresh_process_records(
    tmp_path: Path, run_id: str
) -> None:
    short = tmp_path / "short.toml"  # the paper's world, one simulated second
    short.write_text(resolve("paper_static").read_text() + "\n[sim]\nmax_time_s = 1.0\n")
    plan = "pusher_restart"  # a kill and a restart: the most state a run can leave behind
    with WarmPool(1) as pool:
        for i in range(50):
            faults = ("perception_loss_30", None)[i % 2]
            code, out, err, _ = pool.run(
                spec(str(short), i, f"{run_id}-w{i}", record=False, faults=faults)
            )
            assert code == 1, err[-2000:]  # not delivered in one second: a verdict all the same
            assert last_report(out).ticks == 10
        warm_path = tmp_path / "warm.mcap"
        code, out, err, _ = pool.run(
            spec("paper_static", 3, f"{run_id}-warm", recording_path=str(warm_path), faults=plan)
        )
    assert code == 0, err[-2000:]
    warm = last_report(out)
    fresh_path = tmp_path / "fresh.mcap"
    result = fresh_run(
        spec("paper_static", 3, f"{run_id}-fresh", recording_path=str(fresh_path), faults=plan)
    )
    assert result.returncode == 0, result.stderr[-2000:]
    fresh = result.summary
    assert (warm.ticks, warm.mean_deviation_m) == (fresh.ticks, fresh.mean_deviation_m)
    on_warm = recorded_payloads(warm_path, f"{run_id}-warm")
    on_fresh = recorded_payloads(fresh_path, f"{run_id}-fresh")
    assert sorted(on_warm) == sorted(on_fresh)
    assert [k for k in sorted(on_warm) if on_warm[k] != on_fresh[k]] == []
