"""`pushwatch sweep`: grid, plan files, aggregation, table and figure from fake run results."""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

import msgspec
import pytest
from rich.console import Console

from pushwatch.faults import Action, FaultEngine, load
from pushwatch.launch import sweep
from pushwatch.launch.report import RunReport, encode_report
from pushwatch.launch.spec import RunSpec
from pushwatch.launch.sweep import Cell, RunRecord

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    return parser.parse_args(list(argv))


def summary(success: bool, dev: float, t: float, collisions: int = 0, wheels: int = 0) -> RunReport:
    return RunReport(
        success=success,
        reason="x",
        sim_time_s=t,
        wall_time_s=1.0,
        final_distance_m=0.9,
        mean_deviation_m=dev,
        max_deviation_m=2 * dev,
        obstacle_collisions=collisions,
        wheel_limit_violations=wheels,
        seed=0,
        clock="lockstep",
        scenario="paper_static",
        run_id="r",
    )


def record(drop: float, delay: int, seed: int, s: RunReport | None) -> RunRecord:
    return RunRecord(drop, delay, seed, 0 if s else None, s, None if s else "exit None: boom", 1.0)


FAKE = [
    record(0.0, 0, 0, summary(True, 0.002, 40.0)),
    record(0.0, 0, 1, summary(True, 0.004, 50.0)),
    record(0.4, 0, 0, summary(False, 0.010, 180.0, collisions=2)),
    record(0.4, 0, 1, summary(True, 0.006, 60.0, wheels=3)),
    record(0.0, 2, 0, summary(True, 0.003, 45.0)),
    record(0.0, 2, 1, None),
    record(0.4, 2, 0, summary(False, 0.020, 180.0)),
    record(0.4, 2, 1, summary(False, 0.030, 180.0)),
]


def test_arguments_and_defaults() -> None:
    args = parse(
        "paper_static", "--drop", "0,0.1,0.2,0.4", "--delay", "0,2,4", "--seeds", "3", "--jobs", "2"
    )
    assert args.drop == [0.0, 0.1, 0.2, 0.4] and args.delay == [0, 2, 4]
    assert (args.seeds, args.jobs, args.clock, args.placement) == (3, 2, "lockstep", "composed")
    assert sweep.keys_of(args) == ["agent/watcher/perception"]
    more = parse("wall", "--keys", "agent/*/cmd,agent/*/state", "--keys", "sim/*/pose")
    assert sweep.keys_of(more) == ["agent/*/cmd", "agent/*/state", "sim/*/pose"]
    assert more.drop == [0.0] and more.delay == [0] and more.jobs >= 1


@pytest.mark.parametrize(
    "argv",
    [["--drop", "0,1.5"], ["--drop", "x"], ["--delay", "-1"], ["--seeds", "0"], ["--delay", "0.5"]],
)
def test_bad_arguments_are_refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        parse("paper_static", *argv)
    assert exit_.value.code == 2


def test_grid_is_every_cell_once_sorted_by_delay_then_drop() -> None:
    cells = sweep.grid([0.4, 0.0, 0.1, 0.1], [2, 0])
    assert cells == [
        Cell(0, 0.0),
        Cell(0, 0.1),
        Cell(0, 0.4),
        Cell(2, 0.0),
        Cell(2, 0.1),
        Cell(2, 0.4),
    ]
    assert Cell(2, 0.1).name == "drop0.1_delay2"


def test_cell_plans_are_valid_files_with_the_rules_of_the_cell(tmp_path: Path) -> None:
    keys = ["agent/watcher/perception", "agent/*/state"]
    paths = sweep.write_plans(sweep.grid([0.0, 0.2], [0, 3]), keys, tmp_path / "plans")
    assert sorted(p.name for p in paths.values()) == [
        "drop0.2_delay0.toml", "drop0.2_delay3.toml", "drop0_delay0.toml", "drop0_delay3.toml"
    ]  # fmt: skip
    assert load(paths[Cell(0, 0.0)]).rules == []
    both = load(paths[Cell(3, 0.2)])
    assert [r.name for r in both.rules] == ["sweep_drop", "sweep_delay"]
    assert (
        both.rules[0].keys == keys
        and both.rules[0].drop is not None
        and both.rules[0].drop.probability == 0.2
    )
    assert both.rules[1].delay is not None and both.rules[1].delay.ticks == 3
    d = FaultEngine(both, 0, "pusher_l").on_message("agent/pusher_r/state", "pusher_r", 1, 10, 1.0)
    assert d.action in (Action.DROP, Action.HOLD)


def test_run_command() -> None:
    assert sweep.run_spec("paper_static", 3, Path("p.toml")) == RunSpec(
        scenario="paper_static", seed=3, clock="lockstep", placement="composed",
        faults="p.toml", record=False, progress=False, json_report=True,
    )  # fmt: skip
    cmd = sweep.run_command("paper_static", 3, Path("p.toml"), placement="processes", python="py")
    assert cmd == [
        "py", "-m", "pushwatch", "run", "paper_static", "--seed=3", "--clock=lockstep",
        "--rate=1.0", "--faults=p.toml", "--no-record", "--no-progress", "--json",
    ]  # fmt: skip
    composed = sweep.run_command("paper_static", 3, Path("p.toml"), python="py")
    assert "--placement=composed" in composed
    realtime = sweep.run_command("wall", 0, Path("q.toml"), clock="realtime", python="py")
    assert "--clock=realtime" in realtime


def test_parse_summary_takes_the_last_line() -> None:
    line = encode_report(summary(True, 0.001, 10.0))
    assert sweep.parse_summary(f"table\n{line}\n\n") == summary(True, 0.001, 10.0)
    assert sweep.parse_summary("table only") is None
    assert sweep.parse_summary("") is None
    assert sweep.parse_summary("[1, 2]") is None
    assert sweep.parse_summary('{"success": true}') is None  # not a whole report


def test_record_of_keeps_the_error_when_there_is_no_summary() -> None:
    failed = encode_report(summary(False, 0.01, 180.0))
    ok = sweep.record_of(Cell(2, 0.1), 5, 1, f"table\n{failed}\n", "", 3.0)
    assert (ok.drop, ok.delay_ticks, ok.seed, ok.returncode, ok.error) == (0.1, 2, 5, 1, None)
    assert ok.summary == summary(False, 0.01, 180.0)
    bad = sweep.record_of(
        Cell(0, 0.0), 1, 2, "", "warning\npushwatch run: unknown scenario 'x'", 0.1
    )
    assert bad.summary is None and bad.error == "exit 2: pushwatch run: unknown scenario 'x'"
    skewed = sweep.record_of(Cell(0, 0.0), 1, 0, '{"success": false}', "", 0.1)
    assert skewed.summary is None and skewed.error is not None
    assert skewed.error.startswith("exit 0: not a run report") and "`reason`" in skewed.error


def test_aggregate_per_cell() -> None:
    stats = {(s.drop, s.delay_ticks): s for s in sweep.aggregate(FAKE)}
    assert list(stats) == [(0.0, 0), (0.4, 0), (0.0, 2), (0.4, 2)]
    clean = stats[(0.0, 0)]
    assert (clean.runs, clean.successes, clean.success_rate, clean.errors) == (2, 2, 1.0, 0)
    assert clean.mean_deviation_m == pytest.approx(
        0.003
    ) and clean.mean_time_to_goal_s == pytest.approx(45.0)
    lossy = stats[(0.4, 0)]
    assert lossy.success_rate == 0.5 and lossy.mean_time_to_goal_s == pytest.approx(60.0)
    assert lossy.mean_deviation_m == pytest.approx(0.008)  # failed runs count for the deviation
    assert (lossy.collisions, lossy.wheel_limit_violations) == (2, 3)
    half = stats[(0.0, 2)]
    assert (half.runs, half.errors, half.success_rate) == (
        2,
        1,
        1.0,
    )  # rate over runs with a summary
    worst = stats[(0.4, 2)]
    assert worst.success_rate == 0.0 and worst.mean_time_to_goal_s is None


def test_table_shows_every_cell() -> None:
    console = Console(width=200, record=True)
    console.print(sweep.stats_table(sweep.aggregate(FAKE), "t"))
    text = console.export_text()
    assert "1/2" in text and "50%" in text and "8.0" in text and "25.0" in text and "–" in text


def test_plot_writes_a_png(tmp_path: Path) -> None:
    png = sweep.plot(sweep.aggregate(FAKE), tmp_path / "out" / "sweep.png", "title")
    assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 10_000


def test_run_all_runs_in_parallel_and_keeps_job_order() -> None:
    active, peak, lock = [0], [0], threading.Lock()

    def fake(spec: RunSpec) -> tuple[int | None, str, str, float]:
        with lock:
            active[0] += 1
            peak[0] = max(peak[0], active[0])
        time.sleep(0.05 if spec.seed % 2 else 0.01)
        with lock:
            active[0] -= 1
        return 0, encode_report(summary(True, 0.001, 10.0)), "", 0.0

    jobs = [(Cell(0, 0.0), s, RunSpec(scenario="paper_static", seed=s)) for s in range(8)]
    records = sweep.run_all(jobs, fake, workers=4)
    assert [r.seed for r in records] == list(range(8)) and peak[0] > 1


def test_runner_kills_a_run_that_times_out() -> None:
    runner = sweep.Runner(timeout_s=0.5)
    code, _out, err, wall = runner.run([sys.executable, "-c", "import time; time.sleep(30)"])
    assert code is None and "timed out" in err and wall < 10


def test_report_writes_results_and_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = parse(
        "paper_static",
        "--drop",
        "0,0.4",
        "--delay",
        "0,2",
        "--seeds",
        "2",
        "--json",
        "--out",
        str(tmp_path),
    )
    code = sweep.report(args, ["agent/watcher/perception"], tmp_path, FAKE)
    assert code == 1  # one run produced no summary
    doc = json.loads((tmp_path / "results.json").read_text())
    assert len(doc["runs"]) == 8 and len(doc["cells"]) == 4 and doc["seeds"] == [0, 1]
    assert doc["runs"][0]["summary"] == msgspec.to_builtins(FAKE[0].summary)
    assert doc["runs"][5]["summary"] is None and doc["runs"][5]["error"] == "exit None: boom"
    assert (tmp_path / "sweep.png").read_bytes()[:8] == PNG_MAGIC
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last["cells"][0]["success_rate"] == 1.0


def test_bad_inputs_exit_2_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert sweep.main(parse("no_such_scenario", "--out", str(tmp_path))) == 2
    assert "unknown scenario" in capsys.readouterr().err
    assert (
        sweep.main(parse("paper_static", "--keys", "pushwatch/x/sim/clock", "--out", str(tmp_path)))
        == 2
    )
    assert "relative to pushwatch/<run-id>/" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_sweep_end_to_end(tmp_path: Path) -> None:
    """Two cells, one seed, real runs."""
    out = tmp_path / "sweep"
    args = parse(
        "paper_static",
        "--drop",
        "0,0.3",
        "--seeds",
        "1",
        "--jobs",
        "2",
        "--no-progress",
        "--out",
        str(out),
    )
    assert sweep.main(args) == 0
    doc = json.loads((out / "results.json").read_text())
    assert [r["error"] for r in doc["runs"]] == [None, None]
    clean = doc["cells"][0]
    assert clean["drop"] == 0.0 and clean["success_rate"] == 1.0
    assert (out / "sweep.png").read_bytes()[:8] == PNG_MAGIC
    assert sorted(p.name for p in (out / "plans").iterdir()) == [
        "drop0.3_delay0.toml",
        "drop0_delay0.toml",
    ]


def test_sweep_passes_each_seed_to_its_run(tmp_path: Path) -> None:
    """The subprocess, JSON and report path with real `pushwatch run`s, one per seed."""
    out = tmp_path / "sweep"
    args = parse("paper_static", "--seeds", "2", "--jobs", "2", "--no-progress", "--out", str(out))
    assert sweep.main(args) == 0
    doc = json.loads((out / "results.json").read_text())
    assert [(r["seed"], r["summary"]["seed"], r["summary"]["success"]) for r in doc["runs"]] == [
        (0, 0, True),
        (1, 1, True),
    ]
    (cell,) = doc["cells"]
    assert cell["success_rate"] == 1.0 and cell["mean_time_to_goal_s"] > 0


def test_warm_composed_workers_and_separate_processes_give_the_same_results(
    tmp_path: Path,
) -> None:
    """`--placement processes` checks the default against the real thing: same figures."""
    results = {}
    for placement in ("composed", "processes"):
        out = tmp_path / placement
        args = parse(
            "paper_static", "--drop", "0,0.3", "--seeds", "1", "--first-seed", "4", "--jobs", "2",
            "--no-progress", "--placement", placement, "--out", str(out),
        )  # fmt: skip
        assert sweep.main(args) == 0
        runs = json.loads((out / "results.json").read_text())["runs"]
        results[placement] = [
            {k: v for k, v in r["summary"].items() if k in FIGURES} | {"seed": r["seed"]}
            for r in runs
        ]
    assert results["composed"] == results["processes"]
    assert all(r["success"] for r in results["composed"])


FIGURES = {
    "success", "reason", "sim_time_s", "final_distance_m", "mean_deviation_m", "max_deviation_m",
    "obstacle_collisions", "wheel_limit_violations", "ticks", "deterministic", "seed", "clock",
}  # fmt: skip
