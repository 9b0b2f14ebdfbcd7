"""Our own scenarios over the bus, in lockstep, with and without moderate sensor noise."""

from __future__ import annotations

from pathlib import Path

import pytest

from bus_schemas.scenario import resolve
from tests.integration.runs import run, spec_for, wait_until_gone

OWN = ["obstacle_left", "obstacle_right", "obstacles_row", "wall", "target_behind"]

# 2 cm range, 0.5° bearing, 1 cm / 0.3° pose: "moderate" as the README documents it.
MODERATE_NOISE = """
[noise]
range_sigma_m = 0.02
bearing_sigma_rad = 0.008727
pose_sigma_m = 0.01
pose_sigma_rad = 0.005236
"""


def with_noise(name: str, folder: Path) -> Path:
    text = resolve(name).read_text()
    assert "[noise]" not in text  # the shipped file is noise-free; we add the table
    path = folder / f"{name}_noisy.toml"
    path.write_text(text + MODERATE_NOISE)
    return path


@pytest.mark.parametrize("noisy", [False, True], ids=["exact", "noisy"])
@pytest.mark.parametrize("scenario", OWN)
def test_own_scenario_delivers_the_box_safely(
    scenario: str, noisy: bool, run_id: str, endpoint: str, tmp_path: Path
) -> None:
    target = str(with_noise(scenario, tmp_path)) if noisy else scenario
    result = run(spec_for(target, run_id, endpoint, record=False, seed=3))
    assert result.returncode == 0, result.stderr[-3000:]
    summary = result.summary
    assert summary.success is True, summary
    assert summary.obstacle_collisions == 0
    assert summary.wheel_limit_violations == 0
    assert summary.mean_deviation_m is not None and summary.mean_deviation_m < 0.0316
    assert wait_until_gone(run_id) == []


def test_noisy_static_ships_with_noise_and_succeeds(run_id: str, endpoint: str) -> None:
    assert "[noise]" in resolve("noisy_static").read_text()
    result = run(spec_for("noisy_static", run_id, endpoint, record=False))
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.summary.obstacle_collisions == 0
