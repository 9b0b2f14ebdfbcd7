"""`pushwatch replay` of a corrupt recording: one line, exit 2, and nothing published."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pushwatch.bus import process
from pushwatch.bus.zenoh_bus import BusConfig, open_bus
from pushwatch.recording.mcap_reader import is_indexed
from pushwatch.recording.replay import Selection, first_log_time_ns, replay_once
from tests.recording.samples import corrupt_chunk, record, run_messages

REPO = Path(__file__).resolve().parents[2]


def replay(path: Path, router: str, run_id: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pushwatch", "replay", str(path), "--connect", router,
         "--run-id", run_id, "--rate", "1000"],
        capture_output=True, text=True, timeout=60, cwd=REPO, check=False,
    )  # fmt: skip


async def heard_while(path: Path, router: str, run_id: str) -> tuple[int, list[str]]:
    """Replay ``path`` while listening to the run it would publish: its exit, then its stderr
    lines and the keys heard."""
    heard: list[str] = []
    loop = asyncio.get_running_loop()
    with open_bus(BusConfig(connect=(router,)), loop) as bus:
        bus.subscribe(f"pushwatch/{run_id}/**", lambda key, _payload: heard.append(key))
        await asyncio.sleep(0.3)
        result = await asyncio.to_thread(replay, path, router, run_id)
        await asyncio.sleep(0.5)
    assert heard == [] or result.returncode == 0, heard[:3]
    return result.returncode, [*result.stderr.strip().splitlines(), *heard]


@pytest.mark.parametrize("finished", [True, False], ids=["indexed", "unfinished"])
def test_a_corrupt_chunk_is_one_line_exit_2_and_nothing_published(
    finished: bool, tmp_path: Path, router: str, run_id: str
) -> None:
    path = tmp_path / "run.mcap"
    record(path, run_messages(60), chunk_size=2048)
    offset = corrupt_chunk(path, which=3)  # past the first chunks: replay would have started
    if not finished:  # cut off the summary: the file is read linearly
        path.write_bytes(path.read_bytes()[: offset + 6000])
        assert not is_indexed(path)
    code, lines = asyncio.run(heard_while(path, router, run_id))
    assert code == 2
    assert len(lines) == 1, lines  # one line on stderr, no message heard
    assert f"chunk at byte {offset}" in lines[0] and "nothing was published" in lines[0]


def test_a_whole_recording_still_replays(tmp_path: Path, router: str, run_id: str) -> None:
    path = tmp_path / "run.mcap"
    sent = run_messages(20)
    record(path, sent, chunk_size=2048)
    code, lines = asyncio.run(heard_while(path, router, run_id))
    assert code == 0
    assert lines[0] == f"pushwatch replay: {len(sent)} messages published"
    assert len(lines) == 1 + len(sent)


class _Bus:
    def __init__(self) -> None:
        self.put_keys: list[str] = []

    def put(self, key: str, payload: bytes) -> None:
        self.put_keys.append(key)


def test_a_file_that_breaks_during_the_replay_stops_it_saying_how_far(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record(path, run_messages(60), chunk_size=2048)
    origin = first_log_time_ns(path)
    assert origin is not None
    corrupt_chunk(path, which=3)  # after the check, as if the file changed under the replay
    bus = _Bus()
    sel = Selection(path, (), None, None)
    started = time.monotonic()
    with pytest.raises(process.Failed, match=r"replay stopped after \d+ messages: .*chunk"):
        asyncio.run(replay_once(bus, sel, origin, 1e6, "x"))  # type: ignore[arg-type]
    assert bus.put_keys and time.monotonic() - started < 10
