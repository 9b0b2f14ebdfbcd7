"""analyze_command: exit codes 0/1/2, the JSON line, the files, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pushwatch.analysis.command import analyze_command, default_out_dir
from pushwatch.analysis.metrics import RUN_KEYS
from tests.analysis import synthetic as syn


def last_json(out: str) -> dict[str, object]:
    data: dict[str, object] = json.loads(out.strip().splitlines()[-1])
    return data


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("pushwatch: error: ")
    return lines[0]


def test_success_exits_0_with_one_json_object(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_dir = tmp_path / "out"
    code = analyze_command(str(recording), out_dir=str(out_dir), as_json=True, animate=False)
    out, err = capsys.readouterr()
    assert code == 0, err
    assert len(out.strip().splitlines()) == 1
    data = last_json(out)
    assert list(data)[: len(RUN_KEYS)] == list(RUN_KEYS)
    assert data["success"] is True and data["agrees_with_run"] is True
    assert data["mean_deviation_m"] == syn.EXPECTED_MEAN_DEVIATION_M
    assert data["wheel_limit_violations"] == 1 and data["obstacle_collisions"] == 1
    assert data["animation"] is None
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == [
        "analysis.json",
        "deviation.png",
        "foxglove-layout.json",
        "modes.png",
        "roles.png",
        "trajectories.png",
        "wheels.png",
    ]
    assert json.loads((out_dir / "analysis.json").read_text())["success"] is True
    assert err == ""


def test_failed_run_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    opts = syn.Options(truck_x_m=7.0, reason="time limit reached")
    path = syn.write_synthetic(tmp_path / "failed.mcap", opts)
    assert analyze_command(str(path), out_dir=None, as_json=True, animate=False) == 1
    data = last_json(capsys.readouterr().out)
    assert data["success"] is False and data["reason"] == "time limit reached"
    assert (tmp_path / "failed_analysis" / "trajectories.png").exists()  # the default out dir


def test_the_summarys_verdict_decides_the_exit_code(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the simulator says failed although the box is in the goal zone: the recording says so too
    path = syn.write_synthetic(tmp_path / "r.mcap", syn.Options(success_in_summary=False))
    assert analyze_command(str(path), out_dir=None, as_json=True, animate=False) == 1
    data = last_json(capsys.readouterr().out)
    assert data["agrees_with_run"] is False and "success" in data["differences"]  # type: ignore[operator]


def test_a_table_for_humans_and_the_animation(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = analyze_command(str(recording), out_dir=str(tmp_path / "o"), as_json=False, animate=True)
    out, _ = capsys.readouterr()
    assert code == 0
    assert "mean_deviation_m" in out and "agrees with the simulator" in out
    assert "path length [m]" in out  # units survive rich's markup
    assert (tmp_path / "o" / "run.gif").stat().st_size > 0


def test_garbage_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "garbage.mcap"
    path.write_bytes(b"\x00\x01garbage" * 100)
    assert analyze_command(str(path), out_dir=None, as_json=True, animate=True) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert str(path) in one_error_line(err)
    assert not default_out_dir(str(path)).exists()


@pytest.mark.parametrize("kind", ["missing", "empty", "directory", "truncated", "no_truth"])
def test_unreadable_inputs_exit_2(
    kind: str, recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / f"{kind}.mcap"
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "directory":
        path.mkdir()
    elif kind == "truncated":
        path.write_bytes(recording.read_bytes()[:40])
    elif kind == "no_truth":
        from tests.recording.samples import record, run_messages

        record(path, run_messages(3))
    assert analyze_command(str(path), out_dir=None, as_json=False, animate=False) == 2
    one_error_line(capsys.readouterr().err)


def test_unwritable_output_exits_2(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    code = analyze_command(
        str(recording), out_dir=str(blocker / "out"), as_json=True, animate=False
    )
    assert code == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "cannot write" in one_error_line(err)
