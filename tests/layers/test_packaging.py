"""What a wheel user gets: every package, the licence, the deploy/ assets and `deploy init`.

The package list in pyproject.toml is explicit (the deploy/ data package is mapped, which
packages.find cannot do), so a test keeps it whole. Then a real wheel is built, installed into a
folder of its own, and run from outside the checkout: `pushwatch deploy init` must give every
file of deploy/, byte for byte, and the wheel must carry the LICENSE.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

from pushwatch.assets import asset_files, deploy_assets

REPO = Path(__file__).resolve().parents[2]


def _setuptools() -> dict[str, object]:
    config = tomllib.loads((REPO / "pyproject.toml").read_text())
    tool: dict[str, object] = config["tool"]["setuptools"]
    return tool


def test_every_package_of_the_tree_is_listed() -> None:
    listed = set(_setuptools()["packages"])  # type: ignore[call-overload]
    found = {
        ".".join(init.parent.relative_to(REPO).parts)
        for top in ("agents", "bus_schemas", "sim", "pushwatch")
        for init in (REPO / top).rglob("__init__.py")
    }
    assert listed - {"pushwatch.deploy"} == found


def test_in_a_checkout_the_assets_are_the_deploy_folder() -> None:
    assert [rel for rel, _ in asset_files(deploy_assets())] == sorted(
        str(p.relative_to(REPO / "deploy")) for p in (REPO / "deploy").rglob("*") if p.is_file()
    )


def test_a_wheel_carries_the_licence_and_deploy_init_gives_every_asset(tmp_path: Path) -> None:
    source = tmp_path / "source"  # setuptools leaves build/ beside the sources: not in ours
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, source / name)
    for folder in ("agents", "bus_schemas", "sim", "pushwatch", "deploy"):
        shutil.copytree(
            REPO / folder, source / folder, ignore=shutil.ignore_patterns("__pycache__")
        )
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(tmp_path), "."],
        cwd=source, check=True, capture_output=True, timeout=600,
    )  # fmt: skip
    (wheel,) = tmp_path.glob("pushwatch-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(site),
         str(wheel)],
        check=True, capture_output=True, timeout=600,
    )  # fmt: skip
    out = tmp_path / "assets"
    env = {**os.environ, "PYTHONPATH": str(site)}
    result = subprocess.run(
        [sys.executable, "-c", "import pushwatch, sys; from pushwatch.cli import main;"
         f" print(pushwatch.__file__, file=sys.stderr); sys.exit(main(['deploy', 'init', {str(out)!r}]))"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stderr.strip().startswith(str(site))  # the wheel's copy, not the checkout
    expected = {
        str(p.relative_to(REPO / "deploy")): p.read_bytes()
        for p in (REPO / "deploy").rglob("*")
        if p.is_file()
    }
    got = {str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert got == expected
