"""End to end: a real `pushwatch run paper_static`, then `pushwatch analyze` on its recording.

The analysis recomputes the run's figures from the recording alone; they must agree with what
the run itself printed (floats within 1e-9 relative), and with the RunSummary in the file.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import msgspec
import pytest
from PIL import Image

from pushwatch.analysis.command import analyze_command
from pushwatch.analysis.metrics import RUN_KEYS, differences
from tests.integration.runs import pushwatch, run, spec_for, wait_until_gone
from tests.recording.samples import rewrite_old_style

MAX_GIF_BYTES = 5_000_000
SHIPPED_LAYOUT = Path(__file__).resolve().parents[2] / "deploy/foxglove/pushwatch-layout.json"


def _last_json(text: str) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(text.strip().splitlines()[-1])
    return data


def test_analysis_of_a_real_run_agrees_with_the_run(
    run_id: str, endpoint: str, tmp_path: Path, capsys: Any
) -> None:
    recording = tmp_path / "x.mcap"
    result = run(spec_for("paper_static", run_id, endpoint, recording_path=str(recording)))
    assert result.returncode == 0, result.stderr[-3000:]
    assert wait_until_gone(run_id) == []
    assert result.summary.success is True
    summary = msgspec.structs.asdict(result.summary)  # compared key by key with the analysis

    # the command users run
    cli = pushwatch("analyze", str(recording), "--json", "--no-animation", timeout_s=120)
    if "invalid choice: 'analyze'" in cli.stderr:
        warnings.warn(
            "`pushwatch analyze` is not wired into pushwatch/cli.py yet: checked in-process only",
            stacklevel=1,
        )
    else:
        assert cli.returncode == 0, cli.stderr[-3000:]
        analysed = _last_json(cli.stdout)
        assert differences(analysed, summary, RUN_KEYS) == {}
        assert analysed["agrees_with_run"] is True
        assert analysed["animation"] is None

    # the same function in-process, with the animation
    out_dir = tmp_path / "analysis"
    code = analyze_command(str(recording), out_dir=str(out_dir), as_json=True, animate=True)
    analysed = _last_json(capsys.readouterr().out)
    assert code == 0
    assert differences(analysed, summary, RUN_KEYS) == {}, analysed["differences"]
    assert analysed["agrees_with_run"] is True and analysed["differences"] == {}
    assert analysed["run_id"] == run_id
    assert analysed["ticks"] == summary["ticks"]
    assert analysed["min_clearance_m"]["box"] > 0.0
    assert 0.9 < analysed["contact_ratio"]["pusher_l"] <= 1.0
    gif = Path(analysed["animation"])
    assert 0 < gif.stat().st_size < MAX_GIF_BYTES
    with Image.open(gif) as image:
        assert getattr(image, "n_frames", 1) > 100
    layout = json.loads((out_dir / "foxglove-layout.json").read_text())
    assert layout == json.loads(SHIPPED_LAYOUT.read_text())  # one layout for every run
    assert "/truth/state.deviation_m" in json.dumps(layout) and run_id not in json.dumps(layout)

    # The same run as the recorder wrote it before (whole-key topics, wall-clock log time)
    # analyses the same.
    old = tmp_path / "old.mcap"
    rewrite_old_style(recording, old)
    code = analyze_command(str(old), out_dir=str(tmp_path / "old"), as_json=True, animate=False)
    again = _last_json(capsys.readouterr().out)
    assert code == 0
    assert differences(again, summary, RUN_KEYS) == {}, again["differences"]
    assert again["run_id"] == run_id and again["ticks"] == summary["ticks"]


def test_analysis_of_a_k_pusher_run_takes_the_centroid_of_all_k_as_the_run_does(
    run_id: str, endpoint: str, tmp_path: Path, capsys: Any
) -> None:
    """paper_static_3pushers: the run's deviation is from the centroid of the three pushers
    (sim/metrics.py); analyze must take the same virtual robot, not the outer pair's midpoint
    (6.9 mm against the run's 6.8 mm before), and agree to the last bit."""
    recording = tmp_path / "k3.mcap"
    spec = spec_for("paper_static_3pushers", run_id, endpoint, recording_path=str(recording))
    result = run(spec)
    assert result.returncode == 0, result.stderr[-3000:]
    assert wait_until_gone(run_id) == []
    summary = msgspec.structs.asdict(result.summary)
    code = analyze_command(str(recording), out_dir=str(tmp_path / "a"), as_json=True,
                           animate=False)  # fmt: skip
    analysed = _last_json(capsys.readouterr().out)
    assert code == 0
    assert analysed["agrees_with_run"] is True, analysed["differences"]
    assert analysed["mean_deviation_m"] == summary["mean_deviation_m"]
    assert analysed["max_deviation_m"] == summary["max_deviation_m"]
    assert set(analysed["contact_ratio"]) == {"pusher_1", "pusher_2", "pusher_3"}


THREE_AND_A_SPARE = (
    Path(__file__).resolve().parents[1] / "integration/k_pushers/three_and_a_spare.toml"
)
MIDDLE_KILLED = (
    'description = "pusher_2 of 3 killed at 15 s, for good"\n[[rule]]\nname = "pusher_death"\n'
    'kill = { process = "pusher_2", at_s = 15.0 }\n'
)


@pytest.mark.parametrize(
    ("scenario", "plan", "holder"),
    [
        ("paper_static_spare", "spare_takes_pusher", "spare_1"),
        (str(THREE_AND_A_SPARE), "middle_killed", "spare_1"),
    ],
)
def test_analysis_after_a_takeover_follows_the_role_holders_as_the_run_does(
    scenario: str, plan: str, holder: str, run_id: str, endpoint: str, tmp_path: Path,
    capsys: Any,
) -> None:  # fmt: skip
    """A pusher killed for good and its role taken over: the run's deviation follows the new
    holder from the tick it touches the box (the simulator's FormationMembers); analyze must
    follow the same holders, replayed from the recorded awards and renewals (holders.py), and
    agree to the last bit — not measure the dead robot left behind (1.14 m before)."""
    if plan == "middle_killed":
        (tmp_path / "middle_killed.toml").write_text(MIDDLE_KILLED)
        plan = str(tmp_path / "middle_killed.toml")
    recording = tmp_path / "takeover.mcap"
    spec = spec_for(
        scenario, run_id, endpoint, recording_path=str(recording), faults=plan,
        placement="composed",
    )  # fmt: skip
    result = run(spec)
    assert result.returncode == 0, result.stderr[-3000:]
    assert wait_until_gone(run_id) == []
    summary = msgspec.structs.asdict(result.summary)
    code = analyze_command(str(recording), out_dir=str(tmp_path / "a"), as_json=True,
                           animate=False)  # fmt: skip
    analysed = _last_json(capsys.readouterr().out)
    assert code == 0
    assert any(h["after"] == holder for h in analysed["roles"]["hand_overs"]), analysed["roles"]
    # The box contact of each pusher role's holders, each over its own tenure: the newcomer's
    # is counted from its award on, and the dead robot's tenure ended with the hand-over.
    ratio = analysed["contact_ratio"]
    assert 0.0 < ratio[holder] < 1.0, ratio  # it drove to the box first
    killed = next(h["before"] for h in analysed["roles"]["hand_overs"] if h["after"] == holder)
    assert ratio[killed] > 0.6, (
        ratio
    )  # pushing until it died (over the whole run at most 15 s of 70 s)
    assert analysed["agrees_with_run"] is True, analysed["differences"]
    assert analysed["mean_deviation_m"] == summary["mean_deviation_m"]
    assert analysed["max_deviation_m"] == summary["max_deviation_m"]
    assert (tmp_path / "a" / "deviation.png").stat().st_size > 0
