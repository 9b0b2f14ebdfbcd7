"""Topics and keys: one mapping, both topic forms read alike, replay maps topics back to keys."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys, key_of, relative_key, run_id_in_topic, topic_of
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.replay import Plan, Selection, add_arguments, plan, selected
from pushwatch.recording.topics import read_run_topics, run_topics
from tests.recording.samples import Sent, record, record_old_style, run_messages


def test_a_key_and_its_topic_map_back_and_forth() -> None:
    keys = RunKeys("run-1")
    for key in (keys.clock, keys.command("pusher_l"), keys.events("sim"), keys.summary):
        topic = topic_of(key)
        assert topic.startswith("/") and "run-1" not in topic
        assert key_of(topic, "run-1") == key
        assert key_of(topic, "other") == key.replace("run-1", "other")
        assert codec.type_for_topic(topic) is codec.type_for_key(key)
    assert topic_of(keys.clock) == "/sim/clock"
    assert relative_key("/agent/pusher_l/cmd") == "agent/pusher_l/cmd"
    # older files: the whole key is the topic
    assert relative_key(keys.clock) == "sim/clock" and run_id_in_topic(keys.clock) == "run-1"
    assert key_of(keys.clock, "r2") == "pushwatch/r2/sim/clock"
    assert codec.type_for_topic(keys.truth) is m.GroundTruth
    # derived channels and foreign names are no bus keys
    assert relative_key("/foxglove/scene") is None and key_of("/foxglove/scene", "r") is None
    assert relative_key("elsewhere/raw") is None and topic_of("elsewhere/raw") == "elsewhere/raw"
    assert run_id_in_topic("/sim/clock") is None


def test_run_topics_reads_both_forms_alike() -> None:
    new = run_topics({"pushwatch.topics": {"run_id": "r1"}}, ["/sim/clock", "/foxglove/scene"])
    old = run_topics({}, ["pushwatch/r1/sim/clock", "/foxglove/scene"])
    assert new.run_id == old.run_id == "r1"
    assert list(new.keys.values()) == list(old.keys.values()) == ["sim/clock"]
    assert new.key("/sim/clock") == old.key("pushwatch/r1/sim/clock") == "pushwatch/r1/sim/clock"
    assert new.key("/sim/clock", "r9") == "pushwatch/r9/sim/clock"
    assert new.key("/foxglove/scene") is None
    # asked for another run: nothing of this one
    assert run_topics({"pushwatch.topics": {"run_id": "r1"}}, ["/sim/clock"], "r2").keys == {}
    assert run_topics({}, ["pushwatch/r1/sim/clock"], "r2").keys == {}


def test_an_older_file_of_several_runs_needs_to_be_told_which() -> None:
    topics = ["pushwatch/a/sim/clock", "pushwatch/b/sim/clock"]
    with pytest.raises(RecordingError, match=r"several runs \(a, b\)"):
        run_topics({}, topics)
    assert run_topics({"run": {"run_id": "b"}}, topics).keys == {
        "pushwatch/b/sim/clock": "sim/clock"
    }
    assert run_topics({}, topics, "a").keys == {"pushwatch/a/sim/clock": "sim/clock"}


def _replay_args(path: Path, *argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args([str(path), *argv])


@pytest.mark.parametrize("form", ["run-relative", "whole keys"])
def test_replay_maps_topics_back_to_keys_under_the_new_or_the_recorded_run(
    form: str, tmp_path: Path
) -> None:
    sent = run_messages(5, run_id="rec-test")
    path = tmp_path / "run.mcap"
    (record if form == "run-relative" else record_old_style)(path, sent)

    moved = plan(_replay_args(path))
    kept = plan(_replay_args(path, "--keep-keys"))
    assert isinstance(moved, Plan) and isinstance(kept, Plan)
    assert moved.run_id == "rec-test-replay" and kept.run_id == "rec-test"
    got = [(f"{kept.prefix}/{key}", msg.payload) for msg, key in selected(kept.sel, 0)]
    assert got == [(s.key, s.payload) for s in sent]  # the original keys, the original bytes
    only = selected(Selection(path, ("agent/*/cmd",), None, None), 0)
    assert {key for _, key in only} == {
        "agent/watcher/cmd",
        "agent/pusher_l/cmd",
        "agent/pusher_r/cmd",
    }


def test_keep_keys_needs_a_file_that_says_its_run(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record(path, run_messages(2))
    assert read_run_topics(path).run_id == "rec-test"
    foreign = tmp_path / "foreign.mcap"  # topics that carry no run id, and no metadata
    record_old_style(foreign, [Sent("/sim/clock", run_messages(1)[0].payload, 1, 0)])
    assert read_run_topics(foreign).run_id is None
    assert "does not say which run" in str(plan(_replay_args(foreign, "--keep-keys")))
