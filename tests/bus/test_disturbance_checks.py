"""Floor regions and disturbances in a scenario: a bad one is refused at load with one line
naming the file and the field path; a sound one loads, and agents never decode them."""

from __future__ import annotations

from pathlib import Path

import pytest

from bus_schemas.scenario import load, load_agent_view
from tests.bus.test_scenario_checks import VALID, loads_fine, refusal

STRIP = "\n[[floor]]\nname = 'rough'\nx_m = 0.0\ny_m = 4.0\nwidth_m = 10.0\nheight_m = 0.5\nground_mu = 0.4\n"
PATCH = "\n[[floor]]\nx_m = 1.0\ny_m = 2.0\nradius_m = 0.5\ntraction_mu = 0.3\n"


def push(**fields: object) -> str:
    body = "\n".join(f"{k} = {v!r}" for k, v in {"at_s": 5.0, **fields}.items())
    return f"\n[[disturbances.push]]\n{body}\n".replace("'", '"')


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (VALID + "\n[[floor]]\nx_m = 1.0\nground_mu = 0.3\n", "`$.floor[0]` needs exactly one shape"),
        (
            VALID + "\n[[floor]]\nwidth_m = 1.0\nheight_m = 1.0\nradius_m = 1.0\nground_mu = 0.3\n",
            "`$.floor[0]` needs exactly one shape",
        ),
        (VALID + "\n[[floor]]\nradius_m = 1.0\n", "`$.floor[0]` sets neither ground_mu nor traction_mu"),
        (VALID + "\n[[floor]]\nradius_m = 1.0\nground_mu = 20.0\n", "`$.floor[0].ground_mu`"),
        (VALID + "\n[[floor]]\nradius_m = -1.0\nground_mu = 0.2\n", "`$.floor[0].radius_m`"),
        (
            VALID + "\n[[floor]]\nvertices = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]\nground_mu = 0.2\n",
            "`$.floor[0].vertices` must list a convex polygon",
        ),
        (
            VALID + "\n[[floor]]\nx_m = 99999.0\nradius_m = 5.0\nground_mu = 0.2\n",
            "`$.floor[0]` reaches 1e+05 m from the origin",
        ),
        (VALID + "\n[disturbances.box]\nmass_kg = [20.0, 10.0]\n", "`$.disturbances.box.mass_kg` (20, 10): expected [low, high]"),
        (VALID + "\n[disturbances.box]\nmass_kg = [0.0, 10.0]\n", "`$.disturbances.box.mass_kg[0]`"),
        (VALID + "\n[disturbances.box]\nground_mu = [0.1, 5.0]\n", "`$.disturbances.box.ground_mu[1]`"),
        (VALID + "\n[disturbances.box]\ncom_y_m = [-0.5, 0.1]\n", "`$.disturbances.box.com_y_m` reaches 0.5 m: expected at most a quarter of `$.box.width_m` (0.4 m)"),
        (VALID + "\n[disturbances.box]\nheavy = 1\n", "Object contains unknown field `heavy` - at `$.disturbances.box`"),
        (VALID + push(), "`$.disturbances.push[0]` needs exactly one of impulse_ns"),
        (VALID + push(impulse_ns=5.0, force_n=5.0), "`$.disturbances.push[0]` needs exactly one of impulse_ns"),
        (VALID + push(force_n=5.0), "`$.disturbances.push[0].duration_s` is required with force_n"),
        (VALID + push(impulse_ns=5.0, duration_s=1.0), "`$.disturbances.push[0].duration_s` does not apply"),
        (VALID + push(impulse_ns=-5.0), "`$.disturbances.push[0].impulse_ns`"),
        (VALID + push(impulse_ns=5.0, frame="robot"), "`$.disturbances.push[0].frame`"),
        (VALID + push(impulse_ns=5.0, y_m=1.0), "`$.disturbances.push[0]` acts at (0, 1) in the box frame: expected a point on the box"),
        (VALID + push(impulse_ns=5.0, at_s=500.0), "`$.disturbances.push[0].at_s` (500) is not before `$.sim.max_time_s` (180)"),
        (VALID + push(impulse_ns=80.0), "`$.disturbances.push[0]` gives the box (10 kg at its lightest) 8 m/s: expected at most 5 m/s"),
        (
            VALID + "\n[disturbances.box]\nmass_kg = [2.0, 10.0]\n" + push(force_n=30.0, duration_s=1.0),
            "`$.disturbances.push[0]` gives the box (2 kg at its lightest) 15 m/s",
        ),
        (VALID + "\n[disturbances.wheels]\nnoise_sigma = 0.9\n", "`$.disturbances.wheels.noise_sigma`"),
        (
            # 120 rad/s × 5 cm = 6 m/s needs 80 Hz; with the wheels' 1.6 at 3σ, 128 Hz.
            VALID + "\n[sim]\nphysics_hz = 120\n[robot]\nphi_max_radps = 120.0\n[disturbances.wheels]\nscale_sigma = 0.2\n",
            "× 1.6 (`$.disturbances.wheels` at 3σ)",
        ),
    ],
)  # fmt: skip
def test_a_bad_disturbance_is_refused_with_its_field_path(
    tmp_path: Path, text: str, expected: str
) -> None:
    assert expected in refusal(tmp_path, text)


def test_a_sound_disturbed_world_loads_and_agents_never_see_it(tmp_path: Path) -> None:
    text = (
        VALID
        + STRIP
        + PATCH
        + "\n[disturbances.box]\nmass_kg = [8.0, 14.0]\ncom_x_m = [-0.1, 0.1]\n"
        + "\n[disturbances.wheels]\nscale_sigma = 0.03\nnoise_sigma = 0.05\n"
        + push(impulse_ns=10.0, direction_rad=1.57, frame="box", x_m=-0.4, y_m=0.8)
        + push(force_n=20.0, duration_s=0.5, at_s=9.0)
    )
    loads_fine(tmp_path, text)
    path = tmp_path / "world.toml"
    scenario = load(str(path))
    assert scenario.disturbed
    assert [r.name for r in scenario.floor] == ["rough", ""]
    assert scenario.disturbances.push[1].impulse_total_ns == pytest.approx(10.0)
    view = load_agent_view(str(path))  # skips [[floor]] and [disturbances]: it has no such fields
    assert not hasattr(view, "floor") and not hasattr(view, "disturbances")


def test_an_undisturbed_world_says_so(tmp_path: Path) -> None:
    path = tmp_path / "world.toml"
    path.write_text(VALID)
    assert not load(str(path)).disturbed


def test_the_wheels_noise_counts_in_the_top_speed_check_only_when_it_could_matter(
    tmp_path: Path,
) -> None:
    fast = VALID + "\n[sim]\nphysics_hz = 120\n[robot]\nphi_max_radps = 120.0\n"
    loads_fine(tmp_path, fast)  # 80 Hz needed without wheel noise
