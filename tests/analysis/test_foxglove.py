"""The Foxglove view: SceneUpdates valid against Foxglove's own schema, the derived channel, the
layout. (That the shipped schema is the foxglove-sdk's SceneUpdate: tests/viz.)"""

from __future__ import annotations

import json
import tomllib
from fnmatch import fnmatch
from importlib import resources
from pathlib import Path

import jsonschema
import msgspec
import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys, topic_of
from pushwatch.recording.mcap_reader import iter_messages, read_channels
from pushwatch.recording.mcap_writer import RecordingWriter
from pushwatch.recording.topics import read_run_topics
from pushwatch.viz.layout import (
    LAYOUT_TEMPLATE_FILE,
    foxglove_layout,
    layout_template,
    message_path,
)
from pushwatch.viz.scene import (
    FRAME_ID,
    Fragments,
    Scene,
    SceneStream,
    scene_topic,
    scene_update,
)
from pushwatch.viz.scene_schema import (
    SCENE_SCHEMA_FILE,
    SCENE_SCHEMA_NAME,
    scene_schema,
    scene_schema_bytes,
)
from tests.analysis import synthetic as syn

REPO = Path(__file__).resolve().parents[2]


def validator() -> jsonschema.Draft202012Validator:
    """Foxglove's published SceneUpdate schema (pushwatch/viz/data/foxglove/SceneUpdate.json)."""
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


def _truth_at(tick: int) -> m.GroundTruth:
    h = m.Header(sender="sim", seq=tick, tick=tick, stamp_ns=tick * syn.PERIOD_NS)
    return syn.truth_at(h, tick, 5.75)


def test_the_stream_downsamples_to_10_hz_lags_and_flushes_the_end() -> None:
    keys = RunKeys("s")
    stream = SceneStream(keys, lag_ticks=2)
    header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
    assert stream.feed(keys.truth, codec.encode(syn.truth_at(header, 0, 5.75))) == []  # no world
    stream.feed(keys.world, codec.encode(syn.world_description(header)))
    out = [
        [s.stamp_ns for s in stream.feed(keys.truth, codec.encode(_truth_at(t)))] for t in range(7)
    ]
    # Every other tick is shown (10 Hz of 20 Hz), each one two ground truths later.
    ns = syn.PERIOD_NS
    assert out == [[], [], [0], [], [2 * ns], [], [4 * ns]]
    assert stream.feed(keys.truth, codec.encode(_truth_at(7))) == []
    assert stream.feed(keys.truth, b"garbage") == []
    final = stream.feed(keys.summary, b"{}")  # the queued tick 6 and the skipped last tick 7
    assert [s.stamp_ns for s in final] == [6 * ns, 7 * ns]
    assert stream.feed(keys.summary, b"{}") == []


def _scenes(order: list[tuple[str, bytes]], keys: RunKeys) -> list[bytes]:
    stream = SceneStream(keys, interval_ns=0)
    return [s.payload for key, payload in order for s in stream.feed(key, payload)]


def test_a_scene_does_not_depend_on_when_the_perception_arrived() -> None:
    """Two runs whose messages crossed the routers in different orders: the perception of
    tick k-1 before or after the ground truth of tick k. The scenes are the same bytes."""
    keys = RunKeys("s")
    header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
    world = (keys.world, codec.encode(syn.world_description(header)))
    ticks = range(6)
    truths = [(keys.truth, codec.encode(_truth_at(t))) for t in ticks]
    perceptions = [
        (
            keys.perception,
            codec.encode(
                _perception(
                    m.Header(sender="watcher", seq=t, tick=t, stamp_ns=t * syn.PERIOD_NS),
                    [(2.0 + 0.05 * k, 2.0) for k in range(t + 1)],  # the map grows every tick
                )
            ),
        )
        for t in ticks
    ]
    summary = (keys.summary, b"{}")
    early = [world, *(msg for t in ticks for msg in (perceptions[t], truths[t])), summary]
    late = [world, truths[0], *(msg for t in ticks[1:] for msg in (truths[t], perceptions[t - 1]))]
    late += [perceptions[-1], summary]
    assert early != late
    first, second = _scenes(early, keys), _scenes(late, keys)
    assert len(first) == len(ticks)
    assert first == second
    cells = [len(msgspec.json.decode(s)["entities"][-1]["cubes"]) for s in first]
    assert cells == [0, 1, 2, 3, 4, 5]  # tick k shows the map of tick k-1


def _perception(header: m.Header, points: list[tuple[float, float]]) -> m.Perception:
    return m.Perception(
        header=header,
        destination_valid=True,
        destination=m.Point(x_m=5.75, y_m=0.0),
        destination_vx_mps=0.0,
        destination_vy_mps=0.0,
        obstacle_points=tuple(m.Point(x_m=x, y_m=y) for x, y in points),
        map_resolution_m=0.05,
    )


def test_remembered_fragments_give_the_bytes_of_a_scene_built_afresh() -> None:
    """The recorder's scenes reuse the parts whose inputs did not change; the bytes must be
    those of the reference scene_update at every step — also when a coordinate turns from 0.0
    to -0.0 (equal as floats, different in the JSON), when the truck moves, when the map
    grows, and when the perception goes away."""
    header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
    world = syn.world_description(header)
    maps: list[list[tuple[float, float]] | None] = [
        [(2.025, 2.025)],
        [(2.025, 2.025)],
        [(2.025, 2.025), (2.075, 0.0)],
        [(2.025, 2.025), (2.075, -0.0)],
        None,
        [(2.025, 2.025), (2.075, -0.0)],
    ]
    fragments = Fragments()
    encoder = msgspec.json.Encoder()
    for tick, points in enumerate(maps):
        h = m.Header(sender="sim", seq=tick, tick=tick, stamp_ns=tick * syn.PERIOD_NS)
        truth = syn.truth_at(h, tick, 5.75 + (0.1 if tick >= 3 else 0.0))
        perception = None if points is None else _perception(h, points)
        fresh = encoder.encode(scene_update(world, truth, perception))
        assert encoder.encode(scene_update(world, truth, perception, fragments)) == fresh, tick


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
        run = read_run_topics(source)  # the bus as it was: topics back to keys
        batch = [
            (key, msg.payload)
            for msg in iter_messages(source)
            if (key := run.key(msg.topic)) is not None
        ]
        for i in range(0, len(batch), 7):
            recorder.on_batch(batch[i : i + 7])
    assert recorder.summary_seen.is_set()
    scenes = list(iter_messages(path, keys=[scene_topic]))
    assert len(scenes) == 21
    topics = [msg.topic for msg in iter_messages(path)]
    first_scene = topics.index(scene_topic)
    assert topics[first_scene - 1] == topic_of(keys.truth)  # with the truth that completes it


def test_recorder_survives_a_broken_view(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from pushwatch.nodes.recorder import Recorder

    class Broken(SceneStream):
        def feed(self, key: str, payload: bytes) -> list[Scene]:
            raise RuntimeError("boom")

    keys = RunKeys("r")
    path = tmp_path / "r.mcap"
    with path.open("wb") as stream, RecordingWriter(stream, metadata={}) as writer:
        recorder = Recorder(writer, keys.summary, scene=Broken(keys))
        recorder.on_batch([(keys.truth, b"{}"), (keys.clock, b"{}")])
    assert recorder.scene is None
    assert len(list(iter_messages(path))) == 2
    assert "no Foxglove scene" in capsys.readouterr().err


def test_the_layout_names_run_independent_topics() -> None:
    layout = foxglove_layout()
    panels = layout["configById"]
    assert panels["3D!pushwatch"]["topics"] == {"/foxglove/scene": {"visible": True}}
    values = [p["value"] for p in panels["Plot!deviation"]["paths"]]
    assert values == ["/truth/state.deviation_m", "/truth/state.distance_to_goal_m"]
    assert len(panels["Plot!wheels"]["paths"]) == 6
    modes = [p["value"] for p in panels["StateTransitions!modes"]["paths"]]
    assert modes[0] == "/agent/watcher/state.mode"
    assert panels["RawMessages!events"]["topicPath"] == "/events/sim"
    assert "pushwatch/" not in json.dumps(layout)  # no run prefix, so no run id
    referenced = {layout["layout"]["first"], *_leaves(layout["layout"]["second"])}
    assert referenced == set(panels)


def _leaves(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict)
    return _leaves(node["first"]) + _leaves(node["second"])


def test_topics_with_other_characters_are_quoted() -> None:
    assert message_path("/agent/a.b/state", "mode") == '"/agent/a.b/state".mode'
    assert foxglove_layout(robots=("a.b",))["configById"]["StateTransitions!modes"]["paths"][0][
        "value"
    ] == '"/agent/a.b/state".mode'  # fmt: skip
    assert message_path("/foxglove/scene") == "/foxglove/scene"


def test_the_shipped_layout_is_the_template() -> None:
    shipped = json.loads((REPO / "deploy/foxglove/pushwatch-layout.json").read_text())
    assert shipped == json.loads(json.dumps(foxglove_layout()))
    assert "RUN_ID" not in json.dumps(shipped)  # nothing to fill in: it fits every run


def test_schema_bytes_are_stable() -> None:
    assert scene_schema_bytes() == scene_schema_bytes()
    assert json.loads(scene_schema_bytes())["title"] == "foxglove.SceneUpdate"


def test_the_schema_is_package_data_read_once() -> None:
    shipped = resources.files("pushwatch.viz").joinpath("data", *SCENE_SCHEMA_FILE.split("/"))
    assert json.loads(shipped.read_text(encoding="utf-8")) == scene_schema()
    assert scene_schema() is scene_schema()  # parsed once, then cached
    jsonschema.Draft202012Validator.check_schema(scene_schema())
    assert scene_schema()["title"] == SCENE_SCHEMA_NAME


def test_a_wheel_would_carry_every_data_file() -> None:
    globs = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"
    ]["pushwatch"]
    data = REPO / "pushwatch/viz/data"
    shipped = sorted(str(p.relative_to(data)) for p in data.rglob("*") if p.is_file())
    assert SCENE_SCHEMA_FILE in shipped and "foxglove/LICENSE" in shipped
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
    first = foxglove_layout()
    first["configById"]["3D!pushwatch"]["topics"].clear()
    first["configById"]["Plot!wheels"]["paths"].append({"value": "x"})
    assert foxglove_layout() == json.loads(json.dumps(foxglove_layout()))
    assert foxglove_layout()["configById"]["3D!pushwatch"]["topics"] == {
        scene_topic: {"visible": True}
    }
    assert len(foxglove_layout()["configById"]["Plot!wheels"]["paths"]) == 6
    assert layout_template()["configById"]["Plot!wheels"]["paths"] == []


def test_a_stream_fed_no_truths_holds_a_bounded_number_of_perceptions() -> None:
    from pushwatch.viz.scene import MAX_HELD_PERCEPTIONS

    keys = RunKeys("s")
    stream = SceneStream(keys)
    for tick in range(10 * MAX_HELD_PERCEPTIONS):
        h = m.Header(sender="watcher", seq=tick, tick=tick, stamp_ns=tick * syn.PERIOD_NS)
        stream.feed(keys.perception, codec.encode(_perception(h, [(2.0, 2.0)])))
    assert len(stream._perceptions) == MAX_HELD_PERCEPTIONS
    assert min(stream._perceptions) == 9 * MAX_HELD_PERCEPTIONS  # the newest are kept


def test_the_virtual_robot_of_k_pushers_is_their_centroid() -> None:
    """Three pushers not in a line: the scene's virtual robot is the centroid of all three,
    as the simulator and the analysis take it (sim.metrics.virtual_robot_xy), not the outer
    pair's midpoint; two pushers: their midpoint, as before."""
    header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
    truth = syn.truth_at(header, 0, 5.75)
    at = {"pusher_1": (-0.55, 0.9), "pusher_2": (-0.40, 0.0), "pusher_3": (-0.55, -0.9)}
    three = [
        m.RobotTruth(name=n, pose=syn.pose(x, y), box_contact=True) for n, (x, y) in at.items()
    ]
    truth = msgspec.structs.replace(truth, robots=[*truth.robots, *three])
    world = syn.world_description(header)

    def sphere(pushers: tuple[str, ...]) -> dict[str, float]:
        scene = scene_update(world, truth, pushers=pushers)
        entity = next(e for e in scene["entities"] if e["id"] == "virtual_robot")
        return entity["spheres"][0]["pose"]["position"]  # type: ignore[no-any-return]

    centre = sphere(("pusher_1", "pusher_2", "pusher_3"))
    assert (centre["x"], centre["y"]) == pytest.approx((-1.5 / 3, 0.0))
    left, right = at["pusher_1"], at["pusher_3"]
    pair = sphere(("pusher_1", "pusher_3"))
    assert (pair["x"], pair["y"]) == ((left[0] + right[0]) / 2, (left[1] + right[1]) / 2)
