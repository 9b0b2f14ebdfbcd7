"""The Foxglove layout of pushwatch runs: the shipped panels, filled in per robot. Pure.

The panels (a 3D view of ``/foxglove/scene`` in frame ``world`` with a 1 m grid, a plot of the
deviation and the box–truck distance, a plot of the wheel speed commands, the robots' modes as
state transitions, the simulator's events as raw messages) and how they are arranged are package
data, ``pushwatch/viz/data/layout_template.json``, read once. Its topic slots are empty (the
plots' and the state transitions' ``paths``, the events panel's ``topicPath``):
:func:`foxglove_layout` fills them, one series per robot. Topics are run-independent
(``/truth/state``, ``/agent/<robot>/cmd``: :func:`bus_schemas.keys.topic_of`), so the layout
fits every recording and live view of runs with those robots; the shipped
``deploy/foxglove/pushwatch-layout.json`` is the one for the default robots.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Sequence
from functools import cache
from typing import Any

from bus_schemas.keys import ROBOTS, SIMULATOR, RunKeys, topic_of
from pushwatch.viz.package_data import load_json

__all__ = ["LAYOUT_TEMPLATE_FILE", "foxglove_layout", "layout_template", "message_path"]

LAYOUT_TEMPLATE_FILE = "layout_template.json"

Json = dict[str, Any]

_PLAIN_TOPIC = re.compile(r"^[a-zA-Z0-9_/-]+$")


def message_path(topic: str, field: str = "") -> str:
    """A Foxglove message path: the topic quoted when it holds other characters, then fields."""
    if _PLAIN_TOPIC.match(topic):
        quoted = topic
    else:
        quoted = '"' + topic.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return quoted + (f".{field}" if field else "")


@cache
def layout_template() -> Json:
    """The shipped layout with its topic slots empty; one shared object: do not edit."""
    return load_json(LAYOUT_TEMPLATE_FILE)


# The layout names topics, never a run: any run id gives the same ones.
_ANY_RUN = RunKeys("run")


def foxglove_layout(*, robots: Sequence[str] = ROBOTS) -> Json:
    """The Foxglove layout for runs of ``robots``: 3D scene, deviation and wheel plots, modes,
    events. The same for every run (its topics carry no run id).

    A new object each call (a deep copy of the template, slots filled, key order kept).
    """
    keys = _ANY_RUN

    def series(key: str, field: str, label: str) -> Json:
        return {
            "value": message_path(topic_of(key), field),
            "enabled": True,
            "timestampMethod": "receiveTime",
            "label": label,
        }

    layout = copy.deepcopy(layout_template())
    panels = layout["configById"]
    panels["Plot!deviation"]["paths"] = [
        series(keys.truth, "deviation_m", "deviation [m]"),
        series(keys.truth, "distance_to_goal_m", "box–truck distance [m]"),
    ]
    panels["Plot!wheels"]["paths"] = [
        series(keys.command(robot), field, f"{robot} {side}")
        for robot in robots
        for field, side in (("phi_l_radps", "φ̇_l [rad/s]"), ("phi_r_radps", "φ̇_r [rad/s]"))
    ]
    panels["StateTransitions!modes"]["paths"] = [
        {
            "value": message_path(topic_of(keys.state(robot)), "mode"),
            "timestampMethod": "receiveTime",
            "label": robot,
        }
        for robot in robots
    ]
    panels["RawMessages!events"]["topicPath"] = message_path(topic_of(keys.events(SIMULATOR)))
    return layout
