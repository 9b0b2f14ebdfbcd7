"""Campaigns on a real Ray cluster of two nodes give what the same campaign gives locally.

The cluster (conftest.py, ray_cluster.py) is two `ray start` processes in two network
namespaces, one CPU each, token authentication on; every driver runs in the head's namespace
as `pushwatch sweep --ray HEAD:PORT` or the small driver tests/cluster/drive.py, and the same
runs are made locally on warm workers to compare with.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import msgspec
import pytest

from bus_schemas.scenario import resolve
from pushwatch.launch.report import last_report
from pushwatch.launch.spec import RunSpec
from pushwatch.launch.workers import WarmPool
from pushwatch.recording.mcap_reader import read_metadata
from tests.cluster.ray_cluster import HEAD, NODE, RayCluster
from tests.integration.runs import pushwatch, recorded_payloads

PYTHON = sys.executable
# The figures a run measures about itself (time, memory) and its names: all else must agree.
VOLATILE = {
    "wall_time_s", "run_id", "real_time_factor", "ticks_per_s", "stepping_s", "startup_s",
    "peak_rss_mb", "cpu_s", "recording",
}  # fmt: skip


def short_scenario(folder: Path, sim_s: float = 3.0) -> Path:
    """The paper's world for a few simulated seconds: the user's own file, which must travel."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "short.toml"
    path.write_text(resolve("paper_static").read_text() + f"\n[sim]\nmax_time_s = {sim_s}\n")
    return path


def outcomes(results: Path) -> list[dict[str, Any]]:
    runs: list[dict[str, Any]] = json.loads(results.read_text())["runs"]
    for run in runs:
        run.pop("wall_s")
        if run["summary"] is not None:
            run["summary"] = {k: v for k, v in run["summary"].items() if k not in VOLATILE}
    return runs


def test_a_sweep_on_the_cluster_gives_the_local_sweeps_results(
    ray_cluster: RayCluster, tmp_path: Path
) -> None:
    scenario = short_scenario(tmp_path / "in")
    grid = [str(scenario), "--drop", "0,0.5", "--delay", "0,2", "--seeds", "2", "--no-progress"]

    on_ray = ray_cluster.run(
        [PYTHON, "-m", "pushwatch", "sweep", *grid, "--ray", ray_cluster.address,
         "--out", str(tmp_path / "ray")],
    )  # fmt: skip
    local = pushwatch("sweep", *grid, "--jobs", "2", "--out", str(tmp_path / "local"))

    assert on_ray.returncode == 0, on_ray.stderr[-3000:]
    assert local.returncode == 0, local.stderr[-3000:]
    ray_runs, local_runs = (
        outcomes(tmp_path / "ray/results.json"),
        outcomes(tmp_path / "local/results.json"),
    )
    assert len(ray_runs) == 8
    assert all(run["summary"] is not None for run in ray_runs), ray_runs
    assert ray_runs == local_runs
    assert json.loads((tmp_path / "ray/results.json").read_text())["pool"].startswith("ray ")


def test_recorded_runs_on_the_cluster_record_what_local_runs_record_on_both_nodes(
    ray_cluster: RayCluster, tmp_path: Path, run_id: str
) -> None:
    scenario = short_scenario(tmp_path / "in")

    def specs(where: str) -> list[RunSpec]:
        return [
            RunSpec(
                scenario=str(scenario),
                seed=seed,
                placement="composed",
                faults="pusher_restart",  # a kill and a restart: the most a run does
                recording_path=str(tmp_path / where / f"seed{seed}.mcap"),
                run_id=f"{run_id}-{where}-{seed}",
                progress=False,
                json_report=True,
            )
            for seed in range(4)
        ]

    listed = tmp_path / "specs.json"
    listed.write_bytes(msgspec.json.encode(specs("ray")))
    done = ray_cluster.run(
        [PYTHON, "-m", "tests.cluster.drive", str(listed), "--ray", ray_cluster.address]
    )
    assert done.returncode == 0, done.stderr[-3000:]
    on_ray = msgspec.json.decode(done.stdout.splitlines()[-1], type=list[tuple[Any, ...]])
    with WarmPool(2) as pool:
        local = [pool.run(spec) for spec in specs("local")]

    for seed, ((code, out, err, _), (local_code, local_out, _, _)) in enumerate(
        zip(on_ray, local, strict=True)
    ):
        assert code == local_code, err[-2000:]
        ray_report, local_report = last_report(out), last_report(local_out)
        assert ray_report.recording == str(tmp_path / "ray" / f"seed{seed}.mcap")
        assert (ray_report.ticks, ray_report.mean_deviation_m, ray_report.success) == (
            local_report.ticks, local_report.mean_deviation_m, local_report.success,
        )  # fmt: skip
        ours = recorded_payloads(tmp_path / "ray" / f"seed{seed}.mcap", f"{run_id}-ray-{seed}")
        theirs = recorded_payloads(
            tmp_path / "local" / f"seed{seed}.mcap", f"{run_id}-local-{seed}"
        )
        assert sorted(ours) == sorted(theirs)
        assert [key for key in ours if ours[key] != theirs[key]] == []
    # Each run noted where its worker kept it; every node's workers took some of the runs.
    ran_in = {
        read_metadata(tmp_path / "ray" / f"seed{seed}.mcap")["scenario"]["name"]
        for seed in range(4)
    }
    nodes = {host for host in (HEAD, NODE) for path in ran_in
             if path.startswith(str(ray_cluster.node_tmp(host)))}  # fmt: skip
    assert nodes == {HEAD, NODE}, ran_in


@pytest.mark.parametrize("case", ["no cluster there", "wrong token"])
def test_a_cluster_that_cannot_be_used_is_one_line_and_exit_2(
    ray_cluster: RayCluster, tmp_path: Path, case: str
) -> None:
    head = ray_cluster.lab.ip_of(HEAD)
    address, extra = f"{head}:6399", []  # nobody listens there
    if case == "wrong token":
        wrong = tmp_path / "wrong-token"
        wrong.write_text("0" * 64)
        address, extra = ray_cluster.address, ["env", f"RAY_AUTH_TOKEN_PATH={wrong}"]
    out = tmp_path / "out"

    done = ray_cluster.run(
        [*extra, PYTHON, "-m", "pushwatch", "sweep", "paper_static", "--ray", address,
         "--out", str(out)], timeout_s=60,
    )  # fmt: skip

    assert done.returncode == 2, done.stderr[-3000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(
        f"pushwatch sweep: cannot {'reach' if case == 'no cluster there' else 'connect to'} the Ray cluster at {address}: "
    )
    assert not out.exists()  # nothing started, nothing written


def hunt_outcomes(folder: Path) -> list[dict[str, Any]]:
    """A hunt's results by case, without what a run measures about itself."""
    runs = [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]
    for run in runs:
        run.pop("wall_s")
        run.pop("stderr_tail", None)
        if run["report"] is not None:
            run["report"] = {k: v for k, v in run["report"].items() if k not in VOLATILE}
    return sorted(runs, key=lambda run: run["index"])


def test_a_hunt_on_the_cluster_gives_the_local_hunts_results(
    ray_cluster: RayCluster, tmp_path: Path
) -> None:
    """The same seed draws the same cases; on the cluster they end as they do locally (the
    drawn plans travel with their runs: no shared folder)."""
    scenario = short_scenario(tmp_path / "in", sim_s=6.0)
    hunt = [str(scenario), "--runs", "6", "--seed", "4", "--space", "hostile", "--shrink-max", "0"]
    hunt += ["--no-progress"]
    on_ray = ray_cluster.run(
        [PYTHON, "-m", "pushwatch", "hunt", *hunt, "--ray", ray_cluster.address,
         "--out", str(tmp_path / "ray")],
    )  # fmt: skip
    local = pushwatch("hunt", *hunt, "--jobs", "2", "--out", str(tmp_path / "local"))
    assert on_ray.returncode in (0, 1), on_ray.stderr[-3000:]  # 1: it found violations
    assert local.returncode == on_ray.returncode, local.stderr[-3000:]
    ray_cases, local_cases = hunt_outcomes(tmp_path / "ray"), hunt_outcomes(tmp_path / "local")
    assert [c["index"] for c in ray_cases] == list(range(6))
    assert all(c["report"] is not None for c in ray_cases), ray_cases
    assert ray_cases == local_cases
