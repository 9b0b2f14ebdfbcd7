"""One layout file opens every recording unchanged (issue 15).

The shipped ``deploy/foxglove/pushwatch-layout.json`` names topics, never a run: every topic and
field its panels read must be in the recordings of two different runs (other run ids, other
scenarios), the 3D panel's scene in the frame it follows, and no run id anywhere in the file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from pushwatch.recording.mcap_reader import iter_messages, read_channels
from pushwatch.viz.scene import FRAME_ID, scene_topic
from pushwatch.viz.scene_schema import SCENE_SCHEMA_NAME
from tests.integration.runs import run, spec_for, wait_until_gone

SHIPPED = Path(__file__).resolve().parents[2] / "deploy/foxglove/pushwatch-layout.json"


def read_by_panels(layout: dict[str, Any]) -> dict[str, set[str]]:
    """Every topic the layout's panels read, with the top-level fields they read of it."""
    wanted: dict[str, set[str]] = {}

    def path(value: str) -> None:
        assert not value.startswith('"'), value  # plain topics: no quoting needed
        topic, _, field = value.partition(".")
        fields = wanted.setdefault(topic, set())
        if field:
            fields.add(field.split(".")[0])

    panels = layout["configById"]
    for topic in panels["3D!pushwatch"]["topics"]:
        path(topic)
    for name in ("Plot!deviation", "Plot!wheels", "StateTransitions!modes"):
        for series in panels[name]["paths"]:
            path(series["value"])
    path(panels["RawMessages!events"]["topicPath"])
    return wanted


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[str, Path]]:
    """Two runs of different scenarios under different run ids, recorded (composed: fast)."""
    from tests.conftest import free_port

    folder = tmp_path_factory.mktemp("two")
    made = []
    for scenario in ("paper_static", "obstacle_left"):
        run_id = f"test-layout-{scenario}-{free_port()}"
        path = folder / f"{scenario}.mcap"
        spec = spec_for(
            scenario, run_id, f"tcp/127.0.0.1:{free_port()}", placement="composed",
            recording_path=str(path),
        )  # fmt: skip
        result = run(spec)
        assert result.returncode == 0, result.stderr[-3000:]
        assert wait_until_gone(run_id) == []
        made.append((run_id, path))
    return made


def test_the_shipped_layout_shows_two_different_runs_unchanged(
    two_runs: list[tuple[str, Path]],
) -> None:
    text = SHIPPED.read_text()
    layout = json.loads(text)
    wanted = read_by_panels(layout)
    assert scene_topic in wanted and "/truth/state" in wanted and len(wanted) >= 8
    assert "pushwatch/" not in text and "RUN_ID" not in text
    (first_id, _), (second_id, _) = two_runs
    assert first_id != second_id
    for run_id, path in two_runs:
        assert run_id not in text
        channels = {c.topic: c for c in read_channels(path)}
        assert set(wanted) <= set(channels), set(wanted) - set(channels)
        assert channels[scene_topic].schema_name == SCENE_SCHEMA_NAME
        for topic, fields in wanted.items():
            first = next(iter_messages(path, keys=[topic]), None)
            assert first is not None, f"{path.name}: nothing on {topic}"
            message = json.loads(first.payload)
            assert fields <= set(message), (path.name, topic, fields - set(message))
        scene = json.loads(next(iter_messages(path, keys=[scene_topic])).payload)
        frame = layout["configById"]["3D!pushwatch"]["followTf"]
        assert frame == FRAME_ID and {e["frame_id"] for e in scene["entities"]} == {frame}
