"""The hunt's scheduling on a stand-in pool (no runs): --runs, --time, resuming, bad input."""

from __future__ import annotations

import argparse
import threading
from pathlib import Path

import msgspec
import pytest

from pushwatch.hunt import command
from pushwatch.launch.report import RunReport, encode_report
from pushwatch.launch.spec import RunSpec
from pushwatch.launch.workers import Result

REPORT = RunReport(
    success=True, reason="box delivered to the truck", sim_time_s=45.0, wall_time_s=0.01,
    final_distance_m=0.98, mean_deviation_m=0.001, max_deviation_m=0.004,
    obstacle_collisions=0, wheel_limit_violations=0, seed=0, clock="lockstep",
    scenario="paper_static", ticks=450, deterministic=True, run_id="r",
    min_clearance_m=0.26, max_drive_without_box_m=0.0,
)  # fmt: skip


class StandInPool:
    """Answers every run at once: delivered, unless the seed is odd (then 'time limit')."""

    def __init__(self) -> None:
        self.specs: list[RunSpec] = []
        self._lock = threading.Lock()

    def run(self, spec: RunSpec) -> Result:
        with self._lock:
            self.specs.append(spec)
        report = msgspec.structs.replace(REPORT, seed=spec.seed)
        if spec.seed % 2:
            report = msgspec.structs.replace(report, success=False, reason="time limit reached")
        return 0, encode_report(report) + "\n", "", 0.01

    def abort(self) -> None:
        pass

    def close(self) -> None:
        pass


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    return parser.parse_args(["paper_static", "--no-progress", "--shrink-budget", "0", *argv])


@pytest.fixture
def pool(monkeypatch: pytest.MonkeyPatch) -> StandInPool:
    stand_in = StandInPool()
    monkeypatch.setattr(command, "open_pool", lambda _args: stand_in)
    monkeypatch.setattr(command, "write_failure", lambda *a, **k: {"id": "x"})
    monkeypatch.setattr(command, "finish", lambda *a, **k: 0)
    return stand_in


def test_runs_n_runs_cases_0_to_n_minus_1_and_a_second_start_resumes(
    tmp_path: Path, pool: StandInPool
) -> None:
    out = str(tmp_path / "h")
    assert command.main(parse("--runs", "6", "--out", out, "--check-every", "1000")) == 0
    first = sorted(s.seed for s in pool.specs)
    assert len(first) == 6
    assert command.main(parse("--runs", "9", "--out", out, "--check-every", "1000")) == 0
    assert len(pool.specs) == 9  # only cases 6, 7, 8 ran the second time
    lines = (tmp_path / "h" / "results.jsonl").read_text().splitlines()
    assert len(lines) == 9


def test_time_draws_cases_until_the_time_is_up(tmp_path: Path, pool: StandInPool) -> None:
    assert command.main(parse("--time", "0.5", "--out", str(tmp_path / "t"))) == 0
    assert len(pool.specs) > 2  # it drew on, far beyond a fixed count, and then stopped


def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, pool: StandInPool, capsys: pytest.CaptureFixture[str]
) -> None:
    assert command.main(parse("--runs", "1", "--out", str(tmp_path), "--space", "nope")) == 2
    assert "pushwatch hunt: unknown space 'nope'" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text('[faults.drop]\nkeys = ["x"]\nprobability = [0.9, 0.1]\n')
    assert command.main(parse("--runs", "1", "--out", str(tmp_path), "--space", str(bad))) == 2
    assert "`$.faults.drop.probability` is a range" in capsys.readouterr().err
    only_faults = tmp_path / "faults.toml"
    only_faults.write_text('[faults.drop]\nkeys = ["x"]\nprobability = [0.1, 0.2]\n')
    args = parse("--runs", "1", "--out", str(tmp_path), "--space", str(only_faults), "--worlds")
    assert command.main(args) == 2
    assert "--worlds needs a [worlds] table" in capsys.readouterr().err
    assert pool.specs == []
