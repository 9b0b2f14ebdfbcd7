"""Worlds built in code for the avoidance tests and the replanning sweep (issue 12).

* :func:`gap_scenario`: a passage between two obstacles across a straight route, at a width
  relative to the formation's (the box is 1.6 m wide; with the 0.2 m margin a gap narrower than
  2.0 m must not be driven through), optionally off the route's axis. The watcher drives the
  axis and passes the gap itself (it is 0.3 m wide), so that it keeps the truck in sight.
* :func:`disc_scenario`: a round obstacle (a polygon of ``sides`` vertices) on the route, to
  measure how wide the detour round it is.

Both go through :func:`bus_schemas.scenario.checked`, as a file would. This module imports
only the contract, so benchmarks/replan_sweep.py can load it by path into an older tree.
"""

from __future__ import annotations

import math
from typing import Any

import msgspec

from bus_schemas.scenario import Scenario, checked

ROBOTS: dict[str, Any] = {
    "watcher": {"x_m": 1.5, "y_m": 0.0},
    "pusher_l": {"x_m": -0.55, "y_m": 0.6},
    "pusher_r": {"x_m": -0.55, "y_m": -0.6},
}


def gap_scenario(
    width_m: float,
    *,
    offset_m: float = 0.0,
    at_x_m: float = 8.0,
    depth_m: float = 1.0,
    length_m: float = 3.0,
    truck_x_m: float = 20.0,
) -> Scenario:
    """Two ``depth_m`` × ``length_m`` obstacles at x = ``at_x_m``, leaving a gap of
    ``width_m`` centred at y = ``offset_m``; the truck at (``truck_x_m``, 0)."""
    half = width_m / 2.0
    centre = length_m / 2.0
    obstacles = [
        {"x_m": at_x_m, "y_m": offset_m + s * (half + centre), "width_m": depth_m,
         "height_m": length_m}
        for s in (1.0, -1.0)
    ]  # fmt: skip
    name = f"gap_{width_m:g}" + (f"_off{offset_m:g}" if offset_m else "")
    data = {
        "name": name,
        "description": f"a {width_m:g} m gap between two obstacles at x = {at_x_m:g}",
        "sim": {"max_time_s": 180.0},
        "truck": {"x_m": truck_x_m, "y_m": 0.0},
        "obstacles": obstacles,
        "robots": ROBOTS,
    }
    return checked(msgspec.convert(data, Scenario), name)


def disc_scenario(
    radius_m: float = 1.0,
    *,
    at_x_m: float = 8.0,
    offset_m: float = 0.0,
    sides: int = 16,
    truck_x_m: float = 20.0,
) -> Scenario:
    """A disc of ``radius_m`` (a regular polygon) centred at (``at_x_m``, ``offset_m``).

    The watcher drives the route's axis; a disc across it would make the watcher avoid it too,
    so ``offset_m`` should leave the axis clear (|offset| > radius + 0.15 m watcher radius)."""
    vertices = [
        (at_x_m + radius_m * math.cos(2 * math.pi * k / sides),
         offset_m + radius_m * math.sin(2 * math.pi * k / sides))
        for k in range(sides)
    ]  # fmt: skip
    name = f"disc_{radius_m:g}_off{offset_m:g}"
    data = {
        "name": name,
        "description": f"a {radius_m:g} m-radius disc at ({at_x_m:g}, {offset_m:g})",
        "sim": {"max_time_s": 180.0},
        "truck": {"x_m": truck_x_m, "y_m": 0.0},
        "obstacles": [{"vertices": vertices}],
        "robots": ROBOTS,
    }
    return checked(msgspec.convert(data, Scenario), name)


PAPER_TRUCK = (5.0, 15.0)  # paper_static's truck; the box starts at the origin


def long_wall_scenario(
    way_round: str, *, length_m: float = 12.0, gap_m: float = 1.0, at_m: float = 7.5
) -> Scenario:
    """A ``length_m`` wall (0.3 m thick) across paper_static's route, square to the line from
    the box's start (0, 0) to the truck (5, 15), ``at_m`` along it; it stands out ``gap_m``
    beyond the route's line on the ``way_round`` side ("left" or "right" of the route) and
    reaches ``length_m`` − ``gap_m`` to the other side: the way round is at that one end.

    The wall hides the truck from the start posture, so the watcher searches straight ahead
    (+x, to the route's right) until it sees the truck past the wall's right end."""
    tx, ty = PAPER_TRUCK
    norm = math.hypot(tx, ty)
    ux, uy = tx / norm, ty / norm
    nx, ny = -uy, ux  # the route's left
    side = {"left": 1.0, "right": -1.0}[way_round]
    offset = side * (gap_m - length_m / 2.0)  # the wall's centre, left of the route's line
    name = f"long_wall_{way_round}"
    data = {
        "name": name,
        "description": f"a {length_m:g} m wall across paper_static's route, way round {way_round}",
        "sim": {"max_time_s": 180.0},
        "truck": {"x_m": tx, "y_m": ty},
        "obstacles": [{
            "x_m": ux * at_m + nx * offset, "y_m": uy * at_m + ny * offset,
            "width_m": 0.3, "height_m": length_m, "theta_rad": math.atan2(uy, ux),
        }],
        "robots": ROBOTS,
        "strategy": {"scan_holds": True},  # the wall's far part: ground nobody scanned
    }  # fmt: skip
    return checked(msgspec.convert(data, Scenario), name)
