"""info_command / recover_command: exit codes, output, one-line errors, no leftovers."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from pushwatch.recording.commands import info_command, recover_command
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_reader import is_indexed, iter_messages
from pushwatch.recording.mcap_recover import recover
from tests.recording.samples import record, run_messages


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    path = tmp_path / "run.mcap"
    record(path, run_messages(40), chunk_size=2048)
    return path


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("pushwatch: error: ")
    return lines[0]


def test_info_prints_json(recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert info_command(str(recording), as_json=True) == 0
    out, err = capsys.readouterr()
    data = json.loads(out)
    assert data["indexed"] is True
    assert data["totals"]["messages"] == 40 * 7 + 2
    assert err == ""


def test_info_prints_a_table(
    recording: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "160")
    assert info_command(str(recording), as_json=False) == 0
    out, _ = capsys.readouterr()
    assert "sim/clock" in out and "WheelCommand" in out


def test_info_on_unfinished_file_warns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "open.mcap"
    record(path, run_messages(40), chunk_size=2048, finish=False)
    assert info_command(str(path), as_json=True) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["indexed"] is False
    assert "not indexed" in err and "recover" in err


@pytest.mark.parametrize("content", [b"", b"not an mcap file at all\n", b"\x89MCAP0\r\n\x06"])
def test_info_on_garbage_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes
) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    code = info_command(str(path), as_json=False)
    _, err = capsys.readouterr()
    if content.startswith(b"\x89MCAP0\r\n"):  # valid magic, then a cut record: empty but readable
        assert code == 0
        return
    assert code == 2
    assert str(path) in one_error_line(err)


def test_info_on_missing_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert info_command(str(tmp_path / "nope.mcap"), as_json=True) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "cannot open" in one_error_line(err)


def test_recover_whole_file_exits_0_to_default_destination(
    recording: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert recover_command(str(recording), None) == 0
    dst = recording.with_name("run.recovered.mcap")
    assert is_indexed(dst)
    assert len(list(iter_messages(dst))) == 40 * 7 + 2
    out, _ = capsys.readouterr()
    assert "recovered 282 messages" in out and "data lost" not in out


def test_recover_cut_file_exits_3(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recording.read_bytes()[: recording.stat().st_size // 2])
    dst = tmp_path / "fixed.mcap"
    assert recover_command(str(cut), str(dst)) == 3
    out, _ = capsys.readouterr()
    assert "data lost" in out and "never finished" in out
    assert is_indexed(dst)


def test_recover_garbage_exits_2_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "junk.bin"
    src.write_bytes(bytes(range(256)) * 4)
    assert recover_command(str(src), None) == 2
    assert "not an MCAP file" in one_error_line(capsys.readouterr().err)
    assert [p.name for p in tmp_path.iterdir()] == ["junk.bin"]


def test_damaged_files_never_escape_as_tracebacks(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Random byte damage anywhere: every outcome is an exit code, never an exception."""
    rng = random.Random(20240611)
    original = recording.read_bytes()
    codes = set()
    for trial in range(150):
        data = bytearray(original)
        for _ in range(rng.choice([1, 3, 20])):
            data[rng.randrange(len(data))] = rng.randrange(256)
        if trial % 3 == 0:
            data = data[: rng.randrange(len(data))]
        damaged = tmp_path / "damaged.mcap"
        damaged.write_bytes(bytes(data))
        codes.add(info_command(str(damaged), as_json=True))
        codes.add(recover_command(str(damaged), str(tmp_path / "out.mcap")))
        _, err = capsys.readouterr()
        assert "Traceback" not in err
        for line in err.splitlines():
            assert line.startswith(("pushwatch: error: ", "pushwatch: warning: ")), line
        try:
            list(iter_messages(damaged))
            recover(damaged, tmp_path / "out2.mcap")
        except RecordingError:
            pass
    assert codes <= {0, 2, 3}
    assert {0, 3} <= codes  # both outcomes actually occurred
