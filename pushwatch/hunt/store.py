"""A hunt's results as JSON lines, one per case run, appended as each finishes.

``DIR/hunt.json`` says what the hunt is (scenario, space, seed, worlds); ``DIR/results.jsonl``
has one line per case. A hunt started again on the same DIR with the same parameters reads
the lines back and runs only the cases that have none, so an interrupted hunt resumes where
it stopped (and, cases being a pure function of the seed and index, ends as an uninterrupted
one would). A last line cut off by the interruption is dropped, and its case is run again.
A DIR holding another hunt is refused rather than mixed.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import msgspec

from pushwatch.hunt.draw import Case
from pushwatch.launch.report import RunReport

RESULTS = "results.jsonl"
META = "hunt.json"


class StoreError(Exception):
    """DIR cannot hold this hunt; one line for the user."""


class Found(msgspec.Struct, frozen=True, kw_only=True):
    name: str
    detail: str


class Outcome(msgspec.Struct, frozen=True, kw_only=True):
    """What one case did."""

    index: int
    case: Case
    returncode: int | None
    report: RunReport | None
    error: str | None  # why there is no report
    violations: list[Found]
    determinism_checked: bool  # a second, recorded run compared payloads
    wall_s: float
    stderr_tail: str = ""  # the run's last lines on stderr, for a failed one

    @property
    def failed(self) -> bool:
        return bool(self.violations)


_decoder = msgspec.json.Decoder(Outcome)
_encoder = msgspec.json.Encoder()


class Store:
    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.results = folder / RESULTS
        self._lock = threading.Lock()

    def open(self, meta: dict[str, Any]) -> dict[int, Outcome]:
        """Start or resume the hunt ``meta`` describes; the outcomes already there, by index."""
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / META
        if path.exists():
            try:
                before = json.loads(path.read_text())
            except (OSError, ValueError) as err:
                raise StoreError(f"{path}: unreadable ({err}); use another --out") from None
            if before != meta:
                diff = sorted(
                    k for k in meta.keys() | before.keys() if meta.get(k) != before.get(k)
                )
                raise StoreError(
                    f"{self.folder} holds another hunt (differs in {', '.join(diff)}); "
                    "use another --out or the same parameters to resume it"
                )
        else:
            path.write_text(json.dumps(meta, indent=2) + "\n")
        return self._read()

    def _read(self) -> dict[int, Outcome]:
        if not self.results.exists():
            return {}
        raw = self.results.read_bytes()
        found: dict[int, Outcome] = {}
        good = 0  # bytes up to the last line that decoded
        for line in raw.splitlines(keepends=True):
            if not line.endswith(b"\n"):
                break  # cut off mid-write
            try:
                outcome = _decoder.decode(line)
            except msgspec.DecodeError:
                break
            found[outcome.index] = outcome
            good += len(line)
        if good < len(raw):
            with self.results.open("r+b") as f:
                f.truncate(good)
        return found

    def append(self, outcome: Outcome) -> None:
        line = _encoder.encode(outcome) + b"\n"
        with self._lock, self.results.open("ab") as f:
            f.write(line)
            f.flush()


def encode(outcome: Outcome) -> bytes:
    return _encoder.encode(outcome)
