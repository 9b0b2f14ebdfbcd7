"""A run packed for another machine: its files go with it, its recording comes back.

No cluster here: the parcel runs in a spawned warm worker, as a Ray task would run it, after
the driver's input files are gone, so only what the parcel carries can have been used.
"""

from __future__ import annotations

import multiprocessing
import shutil
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import msgspec
import pytest

from bus_schemas.scenario import resolve
from pushwatch.faults.plan import resolve as resolve_plan
from pushwatch.launch import shipping
from pushwatch.launch.report import last_report
from pushwatch.launch.spec import RunSpec
from pushwatch.launch.workers import WarmPool
from tests.integration.runs import recorded_payloads


@pytest.fixture(scope="module")
def worker() -> Iterator[ProcessPoolExecutor]:
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        yield pool


def inputs(folder: Path) -> tuple[Path, Path]:
    """A short paper world (two simulated seconds) and a loss plan, as the user's own files."""
    folder.mkdir(parents=True)
    scenario = folder / "short.toml"
    scenario.write_text(resolve("paper_static").read_text() + "\n[sim]\nmax_time_s = 2.0\n")
    plan = folder / "loss.toml"
    shutil.copy(resolve_plan("perception_loss_30"), plan)
    return scenario, plan


def spec(scenario: Path, plan: Path, recording: Path, run_id: str) -> RunSpec:
    return RunSpec(
        scenario=str(scenario), seed=5, placement="composed", faults=str(plan),
        recording_path=str(recording), run_id=run_id, progress=False, json_report=True,
    )  # fmt: skip


def test_a_shipped_run_records_what_a_local_run_records_without_the_driver_files(
    tmp_path: Path, run_id: str, worker: ProcessPoolExecutor
) -> None:
    scenario, plan = inputs(tmp_path / "in")
    shipped_recording = tmp_path / "out" / "shipped.mcap"
    packed = shipping.pack(spec(scenario, plan, shipped_recording, run_id))
    assert isinstance(packed, shipping.Packed)
    shutil.rmtree(tmp_path / "in")  # the worker must not need them

    returned = worker.submit(shipping.run_parcel, packed.parcel).result()
    code, out, err, _ = shipping.land(returned, packed.landing)

    assert code == 1, err  # two seconds: not delivered, a verdict all the same
    report = last_report(out)
    assert report.recording == str(shipped_recording)
    assert "pushwatch-run-" not in out + err  # the worker's paths were put back
    assert shipped_recording.is_file()
    scenario, plan = inputs(tmp_path / "in")
    local_recording = tmp_path / "local.mcap"
    with WarmPool(1) as pool:
        local_code, local_out, local_err, _ = pool.run(
            spec(scenario, plan, local_recording, f"{run_id}-local")
        )
    assert local_code == code, local_err
    local = last_report(local_out)
    assert (report.ticks, report.mean_deviation_m) == (local.ticks, local.mean_deviation_m)
    shipped_payloads = recorded_payloads(shipped_recording, run_id)
    local_payloads = recorded_payloads(local_recording, f"{run_id}-local")
    assert sorted(shipped_payloads) == sorted(local_payloads)
    assert [k for k in shipped_payloads if shipped_payloads[k] != local_payloads[k]] == []


def test_a_worker_with_other_software_refuses_the_run_naming_what_differs(
    tmp_path: Path, run_id: str
) -> None:
    scenario, plan = inputs(tmp_path / "in")
    packed = shipping.pack(spec(scenario, plan, tmp_path / "r.mcap", run_id))
    assert isinstance(packed, shipping.Packed)
    parcel = msgspec.msgpack.decode(packed.parcel, type=shipping.Parcel)
    older = {**parcel.stamp, "pymunk": "6.0.0"}
    tampered = msgspec.msgpack.encode(msgspec.structs.replace(parcel, stamp=older))

    code, out, err, _ = shipping.land(shipping.run_parcel(tampered), packed.landing)

    assert code is None and out == ""
    assert "pymunk" in err and "6.0.0 on the driver" in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r.mcap").exists()


def test_a_recording_that_cannot_be_written_here_is_refused_before_sending(
    tmp_path: Path, run_id: str
) -> None:
    scenario, plan = inputs(tmp_path / "in")
    (tmp_path / "taken").mkdir()
    answer = shipping.pack(spec(scenario, plan, tmp_path / "taken", run_id))
    assert not isinstance(answer, shipping.Packed)
    code, out, err, _ = answer
    assert (code, out) == (2, "")
    assert err.startswith("pushwatch run: ") and "is a directory" in err


def test_shipped_names_stay_names_and_user_files_travel(tmp_path: Path, run_id: str) -> None:
    scenario, _ = inputs(tmp_path / "in")
    named = RunSpec(scenario="paper_static", faults="perception_loss_30", record=False)
    packed = shipping.pack(named)
    assert isinstance(packed, shipping.Packed)
    parcel = msgspec.msgpack.decode(packed.parcel, type=shipping.Parcel)
    assert (parcel.scenario_file, parcel.faults_file) == (None, None)
    assert parcel.spec.run_id is not None  # chosen on the driver
    packed = shipping.pack(RunSpec(scenario=str(scenario), run_id=run_id, record=False))
    assert isinstance(packed, shipping.Packed)
    parcel = msgspec.msgpack.decode(packed.parcel, type=shipping.Parcel)
    assert parcel.scenario_file is not None
    assert parcel.scenario_file.data == scenario.read_bytes()
