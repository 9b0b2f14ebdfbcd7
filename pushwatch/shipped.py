"""Files shipped with the package and addressed by name or path (scenarios, fault plans)."""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path


@dataclass(frozen=True)
class ShippedFiles:
    """``<package>/<folder>/*.toml``, e.g. ``ShippedFiles("sim", "scenarios", "scenario")``."""

    package: str
    folder: str
    what: str  # "scenario", "fault plan": for the messages

    def folder_path(self) -> Path:
        return Path(str(resources.files(self.package) / self.folder))

    def names(self) -> list[str]:
        return sorted(p.stem for p in self.folder_path().glob("*.toml"))

    def resolve(self, name_or_path: str) -> Path | str:
        """The file, or (a str) the one-line reason there is none.

        A ``.toml`` suffix or an existing path means a file; anything else is a shipped name.
        """
        path = Path(name_or_path)
        if path.suffix == ".toml" or path.exists():
            return path if path.is_file() else f"{self.what} file {path} does not exist"
        shipped = self.folder_path() / f"{name_or_path}.toml"
        if not shipped.is_file():
            known = ", ".join(self.names())
            return f"unknown {self.what} {name_or_path!r}; shipped {self.what}s: {known}"
        return shipped
