"""Configuration files (scenarios, fault plans): shipped by name or given by path, TOML decoded
into frozen Structs with unknown fields forbidden. The one loader both kinds use.

Every failure is one line meant for the user, naming the file, the field path and what was
expected (msgspec's ``Expected `int`, got `str` - at `$.sim.control_hz```), never a traceback.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TypeVar

import msgspec

T = TypeVar("T")


class ConfigError(Exception):
    """A configuration file that cannot be used; the message is one line meant for the user."""


@dataclass(frozen=True)
class ShippedFiles:
    """``<package>/<folder>/*.toml``, e.g. ``ShippedFiles("bus_schemas", "scenarios", ...)``."""

    package: str
    folder: str
    what: str  # "scenario", "fault plan": for the messages
    error: type[ConfigError] = ConfigError  # what a failure raises (a ConfigError subclass)

    def folder_path(self) -> Path:
        return Path(str(resources.files(self.package) / self.folder))

    def names(self) -> list[str]:
        return sorted(p.stem for p in self.folder_path().glob("*.toml"))

    def resolve(self, name_or_path: str) -> Path:
        """The file. A ``.toml`` suffix or an existing path means a file; anything else is a
        shipped name."""
        path = Path(name_or_path)
        if path.suffix == ".toml" or path.exists():
            if not path.is_file():
                raise self.error(f"{self.what} file {path} does not exist")
            return path
        shipped = self.folder_path() / f"{name_or_path}.toml"
        if not shipped.is_file():
            known = ", ".join(self.names())
            raise self.error(f"unknown {self.what} {name_or_path!r}; shipped {self.what}s: {known}")
        return shipped

    def read(self, name_or_path: str) -> tuple[bytes, str]:
        """The file's bytes and the name to report it by."""
        path = self.resolve(name_or_path)
        try:
            return path.read_bytes(), str(path)
        except OSError as err:
            raise self.error(f"{path}: cannot read: {err.strerror}") from None

    def decode(
        self,
        raw: bytes,
        source: str,
        kind: type[T],
        explain: Callable[[str], str] = lambda message: message,
    ) -> T:
        """TOML bytes into ``kind``; ``explain`` may add to msgspec's message (e.g. the choices)."""
        try:
            tables = tomllib.loads(raw.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
            raise self.error(f"{source}: not valid TOML: {err}") from None
        try:
            return msgspec.convert(tables, kind)
        except msgspec.ValidationError as err:
            raise self.error(f"{source}: {explain(str(err))}") from None
