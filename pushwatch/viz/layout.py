"""A Foxglove layout for one run: the shipped panels, filled in with this run's topics. Pure.

The panels (a 3D view of ``/foxglove/scene`` in frame ``world`` with a 1 m grid, a plot of the
deviation and the box–truck distance, a plot of the wheel speed commands, the robots' modes as
state transitions, the simulator's events as raw messages) and how they are arranged are package
data, ``pushwatch/viz/data/layout_template.json``, read once. Its topic slots are empty (the
plots' and the state transitions' ``paths``, the events panel's ``topicPath``): bus topics carry
the run id (``pushwatch/<run-id>/…``), so :func:`foxglove_layout` fills them per run, and per
robot. ``/foxglove/scene`` is the same in every recording, so the template names it.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Sequence
from functools import cache
from typing import Any

from bus_schemas.keys import ROBOTS, RunKeys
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


def foxglove_layout(run_id: str, *, robots: Sequence[str] = ROBOTS) -> Json:
    """A Foxglove layout for one run: 3D scene, deviation and wheel plots, modes, events.

    A new object each call (a deep copy of the template, slots filled, key order kept).
    """
    keys = RunKeys(run_id)

    def series(topic: str, field: str, label: str) -> Json:
        return {
            "value": message_path(topic, field),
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
            "value": message_path(keys.state(robot), "mode"),
            "timestampMethod": "receiveTime",
            "label": robot,
        }
        for robot in robots
    ]
    panels["RawMessages!events"]["topicPath"] = message_path(keys.events("sim"))
    return layout
