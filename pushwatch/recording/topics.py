"""Which run a recording holds, and which bus key each of its topics stands for. Pure.

Recordings name a bus key by its key relative to the run's prefix (``/sim/clock``, see
:func:`bus_schemas.keys.topic_of`) and say the run id in metadata; files written before this
name every channel by its whole key (``pushwatch/<run-id>/sim/clock``). Every reader goes
through :func:`run_topics`, so both kinds read the same: the topic's form tells them apart.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from typing import NamedTuple

from bus_schemas.keys import ROOT, relative_key, run_id_in_topic
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_reader import read_channels, read_metadata
from pushwatch.recording.mcap_writer import TOPICS_METADATA

__all__ = ["RunTopics", "read_run_topics", "run_topics"]

Metadata = Mapping[str, Mapping[str, str]]


class RunTopics(NamedTuple):
    """The run of a recording and its bus channels."""

    run_id: str | None  # None: the file does not say (no metadata, no topic that carries it)
    keys: dict[str, str]  # topic -> key relative to the run's prefix, e.g. "sim/clock"

    def key(self, topic: str, run_id: str | None = None) -> str | None:
        """The full bus key of ``topic`` under ``run_id`` (default: the recorded run), or None
        for a channel that is no bus key of this run (or a run id nobody knows)."""
        rel = self.keys.get(topic)
        run = run_id or self.run_id
        return None if rel is None or run is None else f"{ROOT}/{run}/{rel}"

    @property
    def prefix(self) -> str | None:
        return None if self.run_id is None else f"{ROOT}/{self.run_id}"


def run_topics(metadata: Metadata, topics: Iterable[str], run_id: str | None = None) -> RunTopics:
    """The recording's run and the bus key of each of its topics (derived channels such as
    ``/foxglove/scene`` are left out).

    The run id is the writer's ``pushwatch.topics`` record, else the ``run`` metadata, else the
    one run an older file's topics carry. ``run_id``: only that run's channels (none if the
    file holds another run). Raises :class:`RecordingError` if an older file holds several runs
    and nothing says which one is meant.
    """
    topics = list(topics)
    recorded_runs = sorted({r for t in topics if (r := run_id_in_topic(t)) is not None})
    said = metadata.get(TOPICS_METADATA, {}).get("run_id") or metadata.get("run", {}).get("run_id")
    if run_id is None:
        run = _choose(said, recorded_runs)
        relative_ones = True
    else:
        run = run_id
        relative_ones = said is None or said == run_id  # run-independent topics: said's run
    keys: dict[str, str] = {}
    for topic in topics:
        rel = relative_key(topic)
        if rel is None:
            continue
        old_run = run_id_in_topic(topic)
        if relative_ones if old_run is None else old_run == run:
            keys[topic] = rel
    return RunTopics(run, keys)


def _choose(said: str | None, recorded_runs: list[str]) -> str | None:
    if said and (not recorded_runs or said in recorded_runs):
        return said
    if len(recorded_runs) > 1:
        raise RecordingError(
            f"the recording holds several runs ({', '.join(recorded_runs)}); cannot tell which"
        )
    return recorded_runs[0] if recorded_runs else said or None


def read_run_topics(path: str | os.PathLike[str], run_id: str | None = None) -> RunTopics:
    """:func:`run_topics` of a file (its metadata and channels)."""
    return run_topics(read_metadata(path), (c.topic for c in read_channels(path)), run_id)
