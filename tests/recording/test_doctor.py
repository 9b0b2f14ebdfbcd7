"""A third-party MCAP checker finds no error in the main job's recording.

``pymcap-cli doctor`` (PyPI) checks a file against the MCAP container specification. It used
to report one error on every recording: a summary offset for the empty AttachmentIndex group.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from tests.conftest import free_port
from tests.integration.runs import run, spec_for


def doctor(path: Path) -> dict[str, Any]:
    # Beside this interpreter (the venv's bin/, not always on PATH); a dev extra of ours.
    exe = shutil.which("pymcap-cli", path=str(Path(sys.executable).parent))
    assert exe is not None, "pymcap-cli is missing: pip install -e '.[dev]'"
    out = subprocess.run(
        [exe, "doctor", "--format", "jsonl", str(path)],
        capture_output=True, text=True, timeout=120, check=False,
    ).stdout  # fmt: skip
    lines = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    summaries = [line for line in lines if line.get("type") == "summary"]
    assert len(summaries) == 1, out[-2000:]
    errors = [line for line in lines if line.get("severity") == "error"]
    return {**summaries[0], "findings": errors}


def test_the_main_jobs_recording_passes_the_doctor(run_id: str, tmp_path: Path) -> None:
    path = tmp_path / "paper_static.mcap"
    spec = spec_for(
        "paper_static", run_id, f"tcp/127.0.0.1:{free_port()}", recording_path=str(path)
    )
    assert run(spec).returncode == 0
    report = doctor(path)
    assert report["errors"] == 0, report["findings"]
    assert report["complete"] is True
    assert report["messages"] > 5000
