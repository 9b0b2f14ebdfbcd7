"""The deploy/ assets (router profiles, systemd units, mTLS templates, the Foxglove layout) for
someone who installed a wheel and has no clone: ``pushwatch deploy init DIR`` copies them out.

In a wheel they are the data package ``pushwatch.deploy`` (pyproject.toml maps it onto the
repository's deploy/ folder); in a source checkout they are that folder itself.
"""

from __future__ import annotations

import shutil
import sys
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

_CHECKOUT_FOLDER = Path(__file__).resolve().parents[1] / "deploy"


def deploy_assets() -> Traversable:
    """The folder the assets are in: the installed data package, else the checkout's deploy/."""
    try:
        folder = resources.files("pushwatch.deploy")
    except ModuleNotFoundError:
        return _CHECKOUT_FOLDER
    return folder if folder.joinpath("README.md").is_file() else _CHECKOUT_FOLDER


def asset_files(root: Traversable) -> list[tuple[str, Traversable]]:
    """Every file below ``root`` as (relative path, file), sorted; Python caches left out."""
    found: list[tuple[str, Traversable]] = []

    def walk(folder: Traversable, prefix: str) -> None:
        for entry in folder.iterdir():
            if entry.name == "__pycache__" or entry.name.endswith(".pyc"):
                continue
            if entry.is_dir():
                walk(entry, f"{prefix}{entry.name}/")
            else:
                found.append((prefix + entry.name, entry))

    walk(root, "")
    return sorted(found, key=lambda item: item[0])


def init(target: Path, *, force: bool = False) -> list[Path]:
    """Copy every asset into ``target``; refuses (FileExistsError) to overwrite unless forced."""
    files = asset_files(deploy_assets())
    clashes = [target / rel for rel, _ in files if (target / rel).exists()]
    if clashes and not force:
        raise FileExistsError(f"{clashes[0]} exists (and {len(clashes) - 1} more); use --force")
    written = []
    for rel, source in files:
        dest = target / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        with source.open("rb") as src, dest.open("wb") as out:
            shutil.copyfileobj(src, out)
        written.append(dest)
    return written


def init_command(target: str, *, force: bool) -> int:
    try:
        written = init(Path(target), force=force)
    except OSError as err:
        print(f"pushwatch deploy init: {err}", file=sys.stderr)
        return 2
    print(
        f"pushwatch deploy init: {len(written)} files in {target} (start with {target}/README.md)"
    )
    return 0
