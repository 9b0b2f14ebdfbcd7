"""The Foxglove view: SceneUpdates valid against their schema, the derived channel, the layout."""

from __future__ import annotations

import json
import time
import tomllib
from fnmatch import fnmatch
from importlib import resources
from pathlib import Path

import jsonschema
import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from pushwatch.recording.mcap_reader import iter_messages, read_channels
from pushwatch.recording.mcap_writer import RecordingWriter
from pushwatch.viz.layout import (
    LAYOUT_TEMPLATE_FILE,
    foxglove_layout,
    layout_template,
    message_path,
)
from pushwatch.viz.scene import FRAME_ID, SceneStream, scene_topic, scene_update
from pushwatch.viz.scene_schema import (
    SCENE_SCHEMA_FILE,
    SCENE_SCHEMA_NAME,
    scene_schema,
    scene_schema_bytes,
)
from tests.analysis import synthetic as syn

REPO = Path(__file__).resolve().parents[2]


def validator() -> jsonschema.Draft202012Validator:
    schema = scene_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def sample_scene() -> dict[str, object]:
    header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
    world = syn.world_description(header)
    truth = syn.truth_at(m.Header(sender="sim", seq=30, tick=30, stamp_ns=1_500_000_000), 30, 5.75)
    perception = m.Perception(
        header=header,
        destination_valid=True,
        destination=m.Point(x_m=5.75, y_m=0.0),
        destination_vx_mps=0.0,
        destination_vy_mps=0.0,
        obstacle_points=(m.Point(x_m=2.025, y_m=2.025), m.Point(x_m=2.075, y_m=2.025)),
        map_resolution_m=0.05,
    )
    return scene_update(world, truth, perception)


def test_scene_update_validates_and_holds_every_entity() -> None:
    scene = sample_scene()
    validator().validate(scene)
    entities = {e["id"]: e for e in scene["entities"]}  # type: ignore[attr-defined]
    assert set(entities) == {
        "obstacles",
        "truck",
        "goal",
        "box",
        "robot/watcher",
        "robot/pusher_l",
        "robot/pusher_r",
        "virtual_robot",
        "mapped_obstacles",
    }
    assert all(e["frame_id"] == "world" for e in entities.values())
    assert entities["box"]["timestamp"] == {"sec": 1, "nsec": 500_000_000}
    box = entities["box"]["cubes"][0]
    assert box["pose"]["position"] == {"x": 3.75, "y": 0.0, "z": 0.5}
    assert box["size"] == {"x": 0.8, "y": 1.6, "z": 1.0}  # depth along the heading
    assert len(entities["mapped_obstacles"]["cubes"]) == 2
    assert len(entities["obstacles"]["triangles"][0]["points"]) == 3 * (2 + 2 * 4)


def test_the_schema_rejects_what_foxglove_would_not_read() -> None:
    scene = sample_scene()
    scene["entities"][0]["timestamp"] = {"sec": 1, "nsec": 2_000_000_000}  # type: ignore[index]
    with pytest.raises(jsonschema.ValidationError):
        validator().validate(scene)
    with pytest.raises(jsonschema.ValidationError):
        validator().validate({"entities": []})


def test_heading_is_a_rotation_about_z() -> None:
    header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
    truth = syn.truth_at(header, 0, 5.75)
    turned = m.GroundTruth(
        header=truth.header,
        sim_time_ns=0,
        box=m.Pose2(x_m=0.0, y_m=0.0, theta_rad=1.5707963267948966),
        truck=truth.truck,
        robots=truth.robots,
        deviation_m=0.0,
        distance_to_goal_m=1.0,
    )
    scene = scene_update(syn.world_description(header), turned)
    box = next(e for e in scene["entities"] if e["id"] == "box")
    q = box["cubes"][0]["pose"]["orientation"]
    assert q == {"x": 0.0, "y": 0.0, "z": pytest.approx(0.707107), "w": pytest.approx(0.707107)}


def test_the_stream_downsamples_to_10_hz_and_flushes_the_end() -> None:
    keys = RunKeys("s")
    stream = SceneStream(keys)
    header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
    assert stream.feed(keys.truth, codec.encode(syn.truth_at(header, 0, 5.75))) is None  # no world
    stream.feed(keys.world, codec.encode(syn.world_description(header)))
    out = []
    for tick in range(0, 7):
        h = m.Header(sender="sim", seq=tick, tick=tick, stamp_ns=tick * syn.PERIOD_NS)
        out.append(stream.feed(keys.truth, codec.encode(syn.truth_at(h, tick, 5.75))))
    assert [o is not None for o in out] == [True, False, True, False, True, False, True]
    h = m.Header(sender="sim", seq=7, tick=7, stamp_ns=7 * syn.PERIOD_NS)
    assert stream.feed(keys.truth, codec.encode(syn.truth_at(h, 7, 5.75))) is None
    assert stream.feed(keys.truth, b"garbage") is None
    final = stream.feed(keys.summary, b"{}")  # the summary shows the skipped last tick
    assert final is not None and stream.last_stamp_ns == 7 * syn.PERIOD_NS
    assert stream.feed(keys.summary, b"{}") is None


def test_scene_building_is_cheap() -> None:
    header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
    world = syn.world_description(header)
    truth = syn.truth_at(header, 3, 5.75)
    started = time.perf_counter()
    for _ in range(200):
        scene_update(world, truth)
    assert (time.perf_counter() - started) / 200 < 0.005  # well under the recorder's budget


def test_the_recording_carries_the_derived_channel(recording: Path) -> None:
    channels = {c.topic: c for c in read_channels(recording)}
    spec = channels[scene_topic]
    assert spec.schema_name == SCENE_SCHEMA_NAME == "foxglove.SceneUpdate"
    assert spec.schema_encoding == "jsonschema" and spec.message_encoding == "json"
    assert json.loads(spec.schema_data) == scene_schema()
    scenes = list(iter_messages(recording, keys=[scene_topic]))
    assert len(scenes) == 21  # every 100 ms of the 2 s run, both ends included
    assert scenes[-1].publish_time_ns == 2_000_000_000
    check = validator()
    for message in (scenes[0], scenes[-1]):
        check.validate(json.loads(message.payload))


def test_writer_registers_an_explicit_schema_once(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    with path.open("wb") as stream, RecordingWriter(stream, metadata={}) as writer:
        writer.add_channel("/a", schema_name="foxglove.SceneUpdate", schema_data=b"{}")
        writer.add_channel("/b", schema_name="foxglove.SceneUpdate", schema_data=b"{}")
        with pytest.raises(ValueError, match="already open"):
            writer.add_channel("/a", schema_name="foxglove.SceneUpdate", schema_data=b"{}")
        writer.write("/a", b'{"deletions":[],"entities":[]}', log_time_ns=1, publish_time_ns=1)
        writer.write("/b", b'{"deletions":[],"entities":[]}', log_time_ns=2, publish_time_ns=2)
    specs = read_channels(path)
    assert [(s.topic, s.schema_name) for s in specs] == [
        ("/a", "foxglove.SceneUpdate"),
        ("/b", "foxglove.SceneUpdate"),
    ]
    assert [msg.schema_name for msg in iter_messages(path)] == ["foxglove.SceneUpdate"] * 2


def test_the_recorder_writes_the_scene_after_ground_truth(tmp_path: Path) -> None:
    from pushwatch.nodes.recorder import Recorder

    source = syn.write_synthetic(tmp_path / "src.mcap")
    keys = RunKeys(syn.RUN_ID)
    path = tmp_path / "recorded.mcap"
    with path.open("wb") as stream, RecordingWriter(stream, metadata={}) as writer:
        recorder = Recorder(writer, keys.summary, scene=SceneStream(keys))
        batch = [(msg.topic, msg.payload) for msg in iter_messages(source)]
        for i in range(0, len(batch), 7):
            recorder.on_batch(batch[i : i + 7])
    assert recorder.summary_seen.is_set()
    scenes = list(iter_messages(path, keys=[scene_topic]))
    assert len(scenes) == 21
    topics = [msg.topic for msg in iter_messages(path)]
    first_scene = topics.index(scene_topic)
    assert topics[first_scene - 1] == keys.truth  # written right after the truth it shows


def test_recorder_survives_a_broken_view(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from pushwatch.nodes.recorder import Recorder

    class Broken(SceneStream):
        def feed(self, key: str, payload: bytes) -> bytes | None:
            raise RuntimeError("boom")

    keys = RunKeys("r")
    path = tmp_path / "r.mcap"
    with path.open("wb") as stream, RecordingWriter(stream, metadata={}) as writer:
        recorder = Recorder(writer, keys.summary, scene=Broken(keys))
        recorder.on_batch([(keys.truth, b"{}"), (keys.clock, b"{}")])
    assert recorder.scene is None
    assert len(list(iter_messages(path))) == 2
    assert "no Foxglove scene" in capsys.readouterr().err


def test_layout_names_this_runs_topics() -> None:
    layout = foxglove_layout("run-1")
    panels = layout["configById"]
    assert panels["3D!pushwatch"]["topics"] == {"/foxglove/scene": {"visible": True}}
    values = [p["value"] for p in panels["Plot!deviation"]["paths"]]
    assert values == [
        "pushwatch/run-1/truth/state.deviation_m",
        "pushwatch/run-1/truth/state.distance_to_goal_m",
    ]
    assert len(panels["Plot!wheels"]["paths"]) == 6
    modes = [p["value"] for p in panels["StateTransitions!modes"]["paths"]]
    assert modes[0] == "pushwatch/run-1/agent/watcher/state.mode"
    assert panels["RawMessages!events"]["topicPath"] == "pushwatch/run-1/events/sim"
    referenced = {layout["layout"]["first"], *_leaves(layout["layout"]["second"])}
    assert referenced == set(panels)


def _leaves(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict)
    return _leaves(node["first"]) + _leaves(node["second"])


def test_topics_with_other_characters_are_quoted() -> None:
    assert message_path("pushwatch/a.b/truth/state", "deviation_m") == (
        '"pushwatch/a.b/truth/state".deviation_m'
    )
    assert message_path("/foxglove/scene") == "/foxglove/scene"


def test_the_shipped_layout_is_the_template() -> None:
    shipped = json.loads((REPO / "deploy/foxglove/pushwatch-layout.json").read_text())
    assert shipped == json.loads(json.dumps(foxglove_layout("RUN_ID")))


def test_schema_bytes_are_stable() -> None:
    assert scene_schema_bytes() == scene_schema_bytes()
    assert json.loads(scene_schema_bytes())["title"] == "foxglove.SceneUpdate"


def test_the_schema_is_package_data_read_once() -> None:
    shipped = resources.files("pushwatch.viz") / "data" / SCENE_SCHEMA_FILE
    assert json.loads(shipped.read_text(encoding="utf-8")) == scene_schema()
    assert scene_schema() is scene_schema()  # parsed once, then cached
    jsonschema.Draft202012Validator.check_schema(scene_schema())
    assert scene_schema()["$id"] == scene_schema()["title"] == SCENE_SCHEMA_NAME


def test_a_wheel_would_carry_every_data_file() -> None:
    globs = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"
    ]["pushwatch"]
    shipped = sorted(p.name for p in (REPO / "pushwatch/viz/data").iterdir())
    assert SCENE_SCHEMA_FILE in shipped
    for name in shipped:
        assert any(fnmatch(f"viz/data/{name}", g) for g in globs), name


def test_the_layout_template_is_package_data_with_the_panels_the_code_fills() -> None:
    shipped = resources.files("pushwatch.viz") / "data" / LAYOUT_TEMPLATE_FILE
    template = layout_template()
    assert json.loads(shipped.read_text(encoding="utf-8")) == template
    assert layout_template() is template  # parsed once, then cached
    panels = template["configById"]
    assert set(panels) == {
        "3D!pushwatch",
        "Plot!deviation",
        "Plot!wheels",
        "StateTransitions!modes",
        "RawMessages!events",
    }
    assert set(_leaves(template["layout"])) == set(panels)
    for slot in ("Plot!deviation", "Plot!wheels", "StateTransitions!modes"):
        assert panels[slot]["paths"] == []  # the run's topics go here
    assert panels["RawMessages!events"]["topicPath"] == ""
    view = panels["3D!pushwatch"]
    assert set(view["topics"]) == {scene_topic}
    assert view["followTf"] == view["layers"]["grid"]["frameId"] == FRAME_ID


def test_each_layout_is_a_new_object() -> None:
    first = foxglove_layout("run-1")
    first["configById"]["3D!pushwatch"]["topics"].clear()
    first["configById"]["Plot!wheels"]["paths"].append({"value": "x"})
    assert foxglove_layout("run-1") == json.loads(json.dumps(foxglove_layout("run-1")))
    assert foxglove_layout("run-1")["configById"]["3D!pushwatch"]["topics"] == {
        scene_topic: {"visible": True}
    }
    assert len(foxglove_layout("run-1")["configById"]["Plot!wheels"]["paths"]) == 6
    assert layout_template()["configById"]["Plot!wheels"]["paths"] == []
