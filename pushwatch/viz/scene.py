"""The ``/foxglove/scene`` channel: a run's ground truth as ``foxglove.SceneUpdate`` JSON. Pure.

The recorder calls :meth:`SceneStream.feed` with every message it writes; after a GroundTruth
(about every ``interval_ns`` of simulation time, 100 ms by default) it gets back one SceneUpdate
payload, which it writes on :data:`scene_topic` with the schema of
:mod:`pushwatch.viz.scene_schema` (``foxglove.SceneUpdate``). Every update carries the whole
scene, so that after a seek (when Foxglove shows only the latest message of a topic) nothing is
missing. Building it afresh is most of what recording costs a run (0.8 ms per update, against
0.1 ms with :class:`Fragments`, which the recorder's stream keeps: the parts that did not change
stay encoded; benchmarks/bench_scene.py). The scene holds:

- ``obstacles``: each obstacle polygon as a 0.5 m tall prism (triangles) with its outline;
- ``truck`` (a translucent cube: the truck is a marker the box must reach) and ``goal`` (the
  circle of ``goal_distance_m`` around it);
- ``box``: a cube of box depth × width × 1 m (the paper's box is 1.6 m × 0.8 m × 1 m);
- ``robot/<name>``: a cylinder of the robot's radius with an arrow along its heading and a label
  naming it and the role it acts in (its newest renewal before the scene's tick; coloured by
  that role: a spare that takes a pusher's role over turns the pusher's colour; grey and
  "silent since" once its renewals stop), and for 2 s after it took a role by an award, when;
- ``roles``: each open auction as a ring at the vacant role's station (its last holder's last
  pose) labelled with the role, the announcer and the close; for 2 s after an award, what it
  granted (or "no bidder") at the same place (roles.py; issue 14);
- ``virtual_robot``: the pushers' centroid (two: their midpoint; the simulator's and the
  analysis's arithmetic, sim.metrics.virtual_robot_xy) and its line to the box centre (the
  distance d whose deviation the paper reports);
- ``mapped_obstacles``: the watcher's shared obstacle cells (its newest Perception of a tick
  before the scene's), as flat cubes.

Frame ``world`` (the simulator's plane, z up); timestamps are simulation time ``{sec, nsec}``.

The layout that shows it with the run's plots is :mod:`pushwatch.viz.layout`.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from typing import Any

import msgspec

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import PUSHERS, ROBOTS, WATCHER, RunKeys
from bus_schemas.roles import WATCHER_ROLE, pusher_index
from bus_schemas.team import formation_team, initial_watcher, robot_ids
from pushwatch.viz.roles import RoleBoard, RolesAt
from sim.metrics import virtual_robot_xy

__all__ = [
    "FRAME_ID",
    "SCENE_INTERVAL_NS",
    "SCENE_LAG_TICKS",
    "SCENE_TOPIC",
    "Fragments",
    "Scene",
    "SceneStream",
    "scene_topic",
    "scene_update",
]

scene_topic = "/foxglove/scene"


def team_scene_topic(team: str) -> str:
    """Where a team's scenes go in a run of several teams (each team's own stream)."""
    return f"/foxglove/team/{team}/scene"


SCENE_TOPIC = scene_topic
FRAME_ID = "world"
SCENE_INTERVAL_NS = 100_000_000  # ~10 Hz of simulation time
MAX_MAPPED_CELLS = 4000  # bounds the size of one update whatever the watcher maps
OBSTACLE_HEIGHT_M = 0.5
BOX_HEIGHT_M = 1.0
TRUCK_HEIGHT_M = 0.4
ROBOT_HEIGHT_M = 0.2
_DECIMALS = 6  # µm: plenty for a view, and half the bytes of full doubles

Json = dict[str, Any]
_ENCODER = msgspec.json.Encoder()

# ------------------------------------------------------------------------------ the scene


def _r(value: float) -> float:
    return round(value, _DECIMALS)


def _time(stamp_ns: int) -> Json:
    return {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}


def _pose(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> Json:
    return {
        "position": {"x": _r(x), "y": _r(y), "z": _r(z)},
        "orientation": {"x": 0.0, "y": 0.0, "z": _r(math.sin(yaw / 2)), "w": _r(math.cos(yaw / 2))},
    }


_IDENTITY = _pose(0.0, 0.0)


def _colour(hex_rgb: str, alpha: float = 1.0) -> Json:
    value = int(hex_rgb.lstrip("#"), 16)
    return {
        "r": round(((value >> 16) & 255) / 255, 4),
        "g": round(((value >> 8) & 255) / 255, 4),
        "b": round((value & 255) / 255, 4),
        "a": alpha,
    }


def _vec(x: float, y: float, z: float) -> Json:
    return {"x": _r(x), "y": _r(y), "z": _r(z)}


_ROBOT_COLOURS = {"watcher": "#1f77b4", "pusher_l": "#2ca02c", "pusher_r": "#ff7f0e"}
_OTHER_ROBOT = "#9467bd"
# By role, when the scene knows the roles: the table form's robots keep their colours.
_ROLE_COLOURS = {WATCHER_ROLE: "#1f77b4", "pusher_1": "#2ca02c", "pusher_2": "#ff7f0e"}
_MORE_PUSHERS = ("#17becf", "#bcbd22", "#e377c2", "#8c564b", "#7f7f7f", "#d62728")
_SPARE = "#9467bd"
_SILENT = "#bdbdbd"
_BOX = _colour("#8c510a", 0.85)
_TRUCK = _colour("#4d4d4d", 0.35)
_OBSTACLE = _colour("#9e9e9e", 0.9)
_OUTLINE = _colour("#252525")
_MAPPED = _colour("#e6550d", 0.9)
_VIRTUAL = _colour("#7b3294")
_WHITE = _colour("#ffffff")


def _entity(entity_id: str, stamp_ns: int, **primitives: Any) -> Json:
    entity: Json = {
        "timestamp": _time(stamp_ns),
        "frame_id": FRAME_ID,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
    }
    for kind in (
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ):
        entity[kind] = primitives.get(kind, [])
    return entity


def _line(
    points: Sequence[tuple[float, float, float]], colour: Json, loop: bool, width: float
) -> Json:
    return {
        "type": 1 if loop else 0,
        "pose": _IDENTITY,
        "thickness": width,
        "scale_invariant": False,
        "points": [_vec(*p) for p in points],
        "color": colour,
        "colors": [],
        "indices": [],
    }


def _prism(vertices: Sequence[tuple[float, float]], height: float) -> Json:
    """Top face (a fan: obstacles are convex, as the simulator keeps them) and the side walls."""
    tri: list[Json] = []
    top = [(x, y, height) for x, y in vertices]
    for i in range(1, len(top) - 1):
        tri += [_vec(*top[0]), _vec(*top[i]), _vec(*top[i + 1])]
    for i, (x0, y0) in enumerate(vertices):
        x1, y1 = vertices[(i + 1) % len(vertices)]
        a, b, c, d = (x0, y0, 0.0), (x1, y1, 0.0), (x1, y1, height), (x0, y0, height)
        tri += [_vec(*a), _vec(*b), _vec(*c), _vec(*a), _vec(*c), _vec(*d)]
    return {"pose": _IDENTITY, "points": tri, "color": _OBSTACLE, "colors": [], "indices": []}


def _circle(
    cx: float, cy: float, radius: float, z: float, segments: int = 48
) -> list[tuple[float, float, float]]:
    return [
        (
            cx + radius * math.cos(2 * math.pi * k / segments),
            cy + radius * math.sin(2 * math.pi * k / segments),
            z,
        )
        for k in range(segments)
    ]


class Fragments:
    """Encoded parts of the scene, remembered per input value (the recorder keeps one).

    Most of a scene is static or changes on a fraction of ticks: the obstacle prisms, the truck
    and its goal circle (for a parked truck), the watcher's mapped cells. :meth:`get` builds a
    part once per input and hands back its JSON as :class:`msgspec.Raw`, which the encoder
    splices in as it is, so the scene's bytes are exactly those of the part built afresh. The
    key is the *encoded* input: bytes compare exactly (0.0 and -0.0, which compare equal as
    floats, differ there, as they do in the output).
    """

    def __init__(self) -> None:
        self._parts: dict[str, tuple[bytes, msgspec.Raw]] = {}

    def get(self, name: str, key: bytes, build: Callable[[], Any]) -> Any:
        held = self._parts.get(name)
        if held is None or held[0] != key:
            held = (key, msgspec.Raw(_ENCODER.encode(build())))
            self._parts[name] = held
        return held[1]


class _Afresh:
    """No memory: every part is built (the reference :func:`scene_update` uses this)."""

    def get(self, name: str, key: bytes, build: Callable[[], Any]) -> Any:
        return build()


def _obstacle_prisms(world: m.WorldDescription) -> list[Json]:
    return [_prism(vertices, OBSTACLE_HEIGHT_M) for vertices in _polygons(world)]


def _obstacle_outlines(world: m.WorldDescription) -> list[Json]:
    return [
        _line([(x, y, OBSTACLE_HEIGHT_M) for x, y in vertices], _OUTLINE, True, 0.02)
        for vertices in _polygons(world)
    ]


def _polygons(world: m.WorldDescription) -> list[list[tuple[float, float]]]:
    polygons = [[(v.x_m, v.y_m) for v in polygon.vertices] for polygon in world.obstacles]
    return [vertices for vertices in polygons if len(vertices) >= 3]


def _truck_cubes(world: m.WorldDescription, t: m.Pose2) -> list[Json]:
    return [
        {
            "pose": _pose(t.x_m, t.y_m, TRUCK_HEIGHT_M / 2, t.theta_rad),
            "size": _vec(world.truck_depth_m, world.truck_width_m, TRUCK_HEIGHT_M),
            "color": _TRUCK,
        }
    ]


def _goal_lines(world: m.WorldDescription, t: m.Pose2) -> list[Json]:
    return [_line(_circle(t.x_m, t.y_m, world.goal_distance_m, 0.02), _OUTLINE, True, 0.03)]


def _box_cubes(world: m.WorldDescription, b: m.Pose2) -> list[Json]:
    return [
        {
            "pose": _pose(b.x_m, b.y_m, BOX_HEIGHT_M / 2, b.theta_rad),
            "size": _vec(world.box_depth_m, world.box_width_m, BOX_HEIGHT_M),
            "color": _BOX,
        }
    ]


def _mapped_cells(perception: m.Perception | None) -> list[Json]:
    if perception is None:
        return []
    size = max(perception.map_resolution_m, 0.02)
    return [
        {"pose": _pose(p.x_m, p.y_m, 0.03), "size": _vec(size, size, 0.06), "color": _MAPPED}
        for p in perception.obstacle_points[:MAX_MAPPED_CELLS]
    ]


def _role_colour(role: str) -> str:
    if role in _ROLE_COLOURS:
        return _ROLE_COLOURS[role]
    index = pusher_index(role)
    return _SPARE if index is None else _MORE_PUSHERS[(index - 3) % len(_MORE_PUSHERS)]


def _robot_label(robot: m.RobotTruth, roles: RolesAt | None, control_hz: float) -> str:
    text = robot.name
    if roles is not None and robot.name in roles.acting:
        text += f" · {roles.acting[robot.name]}"
        if robot.name in roles.silent:
            text += f" (silent since {roles.silent[robot.name] / control_hz:.1f} s)"
        elif robot.name in roles.taken:
            text += f" (took it at {roles.taken[robot.name] / control_hz:.1f} s)"
    return text + (" · box contact" if robot.box_contact else "")


def _robot_entity(
    robot: m.RobotTruth,
    radius: float,
    stamp: int,
    roles: RolesAt | None = None,
    control_hz: float = 10.0,
) -> Json:
    p = robot.pose
    role = None if roles is None else roles.acting.get(robot.name)
    hex_rgb = _ROBOT_COLOURS.get(robot.name, _OTHER_ROBOT) if role is None else _role_colour(role)
    if roles is not None and robot.name in roles.silent:
        hex_rgb = _SILENT  # lost or cut off: its role is not its own for long
    colour = _colour(hex_rgb)
    cylinder = {
        "pose": _pose(p.x_m, p.y_m, ROBOT_HEIGHT_M / 2, p.theta_rad),
        "size": _vec(2 * radius, 2 * radius, ROBOT_HEIGHT_M),
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": colour,
    }
    arrow = {
        "pose": _pose(p.x_m, p.y_m, ROBOT_HEIGHT_M + 0.02, p.theta_rad),
        "shaft_length": 1.2 * radius,
        "shaft_diameter": 0.3 * radius,
        "head_length": 0.6 * radius,
        "head_diameter": 0.7 * radius,
        "color": _WHITE,
    }
    label = {
        "pose": _pose(p.x_m, p.y_m, ROBOT_HEIGHT_M + 0.35),
        "billboard": True,
        "font_size": 14.0,
        "scale_invariant": True,
        "color": colour,
        "text": _robot_label(robot, roles, control_hz),
    }
    return _entity(
        f"robot/{robot.name}", stamp, cylinders=[cylinder], arrows=[arrow], texts=[label]
    )


def _virtual_robot_entity(pushers: Sequence[m.Pose2], truth: m.GroundTruth) -> Json:
    """At the centroid of ``pushers`` (pusher_1 … pusher_k), summed as the simulator sums."""
    b = truth.box
    first, *between, last = ((p.x_m, p.y_m) for p in pushers)
    vx, vy = virtual_robot_xy(first, last, *between)
    sphere = {"pose": _pose(vx, vy, 0.1), "size": _vec(0.12, 0.12, 0.12), "color": _VIRTUAL}
    link = _line([(vx, vy, 0.1), (b.x_m, b.y_m, 0.1)], _VIRTUAL, False, 0.02)
    text = {
        "pose": _pose(vx, vy, 0.4),
        "billboard": True,
        "font_size": 12.0,
        "scale_invariant": True,
        "color": _VIRTUAL,
        "text": f"|d−d0| {truth.deviation_m * 1000:.2f} mm",
    }
    return _entity("virtual_robot", truth.sim_time_ns, spheres=[sphere], lines=[link], texts=[text])


def _text(x: float, y: float, z: float, text: str, colour: Json, size: float = 12.0) -> Json:
    return {
        "pose": _pose(x, y, z),
        "billboard": True,
        "font_size": size,
        "scale_invariant": True,
        "color": colour,
        "text": text,
    }


def _roles_entity(roles: RolesAt, stamp: int, control_hz: float) -> Json:
    """Open auctions (a ring at the vacant role's station) and what was just awarded there; of
    several auctions for one role the one that goes on (the smaller tick, then announcer)."""
    lines: list[Json] = []
    texts: list[Json] = []
    shown: set[str] = set()
    for auction in roles.auctions:
        for role, at in auction.stations:
            if role in shown:
                continue
            shown.add(role)
            colour = _colour(_role_colour(role))
            lines.append(_line(_circle(at.x_m, at.y_m, 0.4, 0.03), colour, True, 0.04))
            closes = f"{auction.close_tick / control_hz:.1f} s"
            what = f"{role} vacant · auction by {auction.announcer}, closes {closes}"
            texts.append(_text(at.x_m, at.y_m, 0.6, what, colour))
    said: set[str] = set()
    for award in reversed(roles.awards):  # the newest first: one line per role
        granted = dict(award.grants)
        for role, at in award.stations:
            if role in said:
                continue
            said.add(role)
            when = f"{award.tick / control_hz:.1f} s"
            what = f"{role} → {granted[role]}" if role in granted else f"{role}: no bidder"
            texts.append(_text(at.x_m, at.y_m, 0.9, f"{what} (awarded {when})", _OUTLINE))
    return _entity("roles", stamp, lines=lines, texts=texts)


def scene_update(
    world: m.WorldDescription,
    truth: m.GroundTruth,
    perception: m.Perception | None = None,
    fragments: Fragments | None = None,
    pushers: tuple[str, ...] = PUSHERS,
    roles: RolesAt | None = None,
) -> Json:
    """The whole scene at one ground-truth instant, as a ``foxglove.SceneUpdate`` object.

    With ``fragments``, the rarely changing parts come from there (as encoded JSON): the
    encoded scene is the same bytes, built in a fraction of the time. ``pushers`` are the
    formation's, pusher_1 … pusher_k, whose centroid is the virtual robot. ``roles``: the roles the
    scene shows (roles.py); None: none known (robots labelled by name alone).
    """
    part: Fragments | _Afresh = fragments if fragments is not None else _Afresh()
    stamp = truth.sim_time_ns
    world_key, truck_key, t = _ENCODER.encode(world), _ENCODER.encode(truth.truck), truth.truck
    entities = [
        _entity(
            "obstacles",
            stamp,
            triangles=part.get("prisms", world_key, lambda: _obstacle_prisms(world)),
            lines=part.get("outlines", world_key, lambda: _obstacle_outlines(world)),
        ),
        _entity("truck", stamp, cubes=part.get("truck", truck_key, lambda: _truck_cubes(world, t))),
        _entity("goal", stamp, lines=part.get("goal", truck_key, lambda: _goal_lines(world, t))),
        _entity("box", stamp, cubes=_box_cubes(world, truth.box)),
    ]
    hz = 1e9 / world.control_period_ns if world.control_period_ns > 0 else 10.0
    entities += [
        _robot_entity(robot, world.robot_radius_m, stamp, roles, hz) for robot in truth.robots
    ]
    if roles is not None:
        entities.append(_roles_entity(roles, stamp, hz))
    poses = {r.name: r.pose for r in truth.robots}
    if len(pushers) >= 2 and all(p in poses for p in pushers):
        entities.append(_virtual_robot_entity([poses[p] for p in pushers], truth))
    cells_key = b"" if perception is None else _ENCODER.encode(
        (perception.map_resolution_m, perception.obstacle_points)
    )  # fmt: skip
    cells = part.get("cells", cells_key, lambda: _mapped_cells(perception))
    entities.append(_entity("mapped_obstacles", stamp, cubes=cells))
    return {"deletions": [], "entities": entities}


class Scene(msgspec.Struct, frozen=True):
    """One SceneUpdate payload and the simulation time it shows."""

    stamp_ns: int
    payload: bytes


class _Ticked(msgspec.Struct):
    """Only the header's tick of a message (every other field is skipped, not decoded)."""

    class _Tick(msgspec.Struct):
        tick: int = 0

    header: _Tick


_DECODE_TICK = msgspec.json.Decoder(_Ticked).decode

# A scene of tick k is built when the ground truth of tick k + SCENE_LAG_TICKS arrives (or the
# run's summary): by then the perception of tick k - 1 has reached the recorder whatever the
# order in which its messages and the simulator's crossed the routers, since in lockstep the
# simulator publishes tick k + 1 only after every agent has sent its commands of tick k.
SCENE_LAG_TICKS = 2
# Perceptions held for scenes still to come: a queued scene is at most the lag behind the newest
# truth, so a few suffice; the bound keeps a stream that is fed no truths from growing.
MAX_HELD_PERCEPTIONS = 4 * SCENE_LAG_TICKS + 8


class SceneStream:
    """Turns the recorded bus into SceneUpdates: feed it every message, it answers with scenes.

    It keeps the run's WorldDescription and the watcher's recent Perceptions. Ground truths are
    shown every ``interval_ns`` of simulation time (the first one always). The scene of tick k
    shows the newest perception of a tick before k — a value fixed by the run, not by arrival
    order — so two identical runs record identical scenes; that is why it is built
    :data:`SCENE_LAG_TICKS` ground truths later (a perception delayed longer than that by a
    fault is not waited for). The run's summary builds what is queued and the last ground truth
    if it was skipped, so the final state is shown. Input it cannot decode is ignored: the
    recorder must never fail because of the view.
    """

    def __init__(
        self,
        keys: RunKeys,
        *,
        interval_ns: int = SCENE_INTERVAL_NS,
        lag_ticks: int = SCENE_LAG_TICKS,
        watcher: str | None = None,
        pushers: tuple[str, ...] | None = None,
        robots: tuple[str, ...] | None = None,
        topic: str = scene_topic,
    ) -> None:
        """``topic``: where its scenes go (one per team in a run of several, each team's
        stream of its keys). ``watcher`` and ``pushers`` are the team's (bus_schemas/team.py):
        whose perception is drawn, whose centroid is the virtual robot (pusher_1 … pusher_k:
        formation_team); ``robots`` every robot of the team, whose roles are shown. Not given
        (a viewer not told the scenario), the team is the one the run's WorldDescription names,
        once it comes (:meth:`_learn_team`); until then, and for a recording from before it
        named one, the table-form team's."""
        self.topic = topic
        self._run_keys = keys
        self._world_key = keys.world
        self._truth_key = keys.truth
        self._summary_key = keys.summary
        self._told = watcher is not None or pushers is not None or robots is not None
        self._team(watcher or WATCHER, pushers or PUSHERS, robots or ROBOTS)
        self._interval_ns = max(int(interval_ns), 0)
        self._lag = max(int(lag_ticks), 0)
        self._world: m.WorldDescription | None = None
        self._perceptions: dict[int, bytes] = {}  # by tick: the first one of each tick
        self._decoded: tuple[int, m.Perception] | None = None
        self._next_ns: int | None = None
        self._queued: list[m.GroundTruth] = []  # to be shown, oldest first
        self._skipped: m.GroundTruth | None = None  # the last truth not selected to be shown
        self._fragments = Fragments()
        self.emitted = 0

    def _team(self, watcher: str, pushers: tuple[str, ...], robots: tuple[str, ...]) -> None:
        keys = self._run_keys
        self._perception_key = keys.perception_of(watcher)
        self._pushers = pushers
        self._roles = RoleBoard(keys, robots)
        # The only keys feed() looks at: a caller may skip every other message (and read
        # them again once the world has come: the team it names may add some).
        self.keys = frozenset(
            (keys.world, keys.truth, self._perception_key, keys.summary, *self._roles.keys)
        )

    def _learn_team(self, world: m.WorldDescription) -> None:
        """The team the world names, unless the caller gave one: the same start roles the
        recorder reads from the scenario (bus_schemas/team.py), so live scenes equal
        recorded ones. A team without its start holders keeps the default (scenario_checks
        makes sure a run's has them)."""
        if self._told or not world.team:
            return
        try:
            pushers = formation_team(world.team)
        except ValueError:
            return
        watcher = initial_watcher(world.team) or WATCHER
        self._team(watcher, pushers, robot_ids(world.team))

    def feed(self, key: str, payload: bytes) -> list[Scene]:
        if key == self._truth_key:
            return self._on_truth(payload)
        if key == self._perception_key:
            self._on_perception(payload)
        elif key in self._roles.keys:
            self._roles.feed(key, payload)
        elif key == self._world_key and self._world is None:
            with contextlib.suppress(codec.DecodeError):
                self._world = codec.decode(m.WorldDescription, payload)
                self._learn_team(self._world)
        elif key == self._summary_key:
            if self._skipped is not None:
                self._queued.append(self._skipped)
                self._skipped = None
            return self._build_up_to(None)
        return []

    def scene_of(self, truth_payload: bytes) -> bytes | None:
        """The scene at this GroundTruth, built now whatever the interval and the lag (for a
        live viewer, or one that has just arrived): it shows the newest perception held of a
        tick before the truth's. None before the world is known or for a payload that is no
        truth."""
        if self._world is None:
            return None
        try:
            truth = codec.decode(m.GroundTruth, truth_payload)
        except codec.DecodeError:
            return None
        return self._build(truth).payload

    def _on_perception(self, payload: bytes) -> None:
        try:
            tick = _DECODE_TICK(payload).header.tick
        except msgspec.DecodeError:
            return
        self._perceptions.setdefault(tick, payload)
        if len(self._perceptions) > MAX_HELD_PERCEPTIONS:  # nobody asked for scenes for a while
            del self._perceptions[min(self._perceptions)]

    def _on_truth(self, payload: bytes) -> list[Scene]:
        if self._world is None:
            return []
        try:
            truth = codec.decode(m.GroundTruth, payload)
        except codec.DecodeError:
            return []
        if self._next_ns is not None and truth.sim_time_ns < self._next_ns:
            self._skipped = truth
        else:
            self._skipped = None
            self._next_ns = truth.sim_time_ns + self._interval_ns
            self._queued.append(truth)
        return self._build_up_to(truth.header.tick - self._lag)

    def _build_up_to(self, tick: int | None) -> list[Scene]:
        """Scenes of the queued truths of ticks up to ``tick`` (None: all of them)."""
        ready = [t for t in self._queued if tick is None or t.header.tick <= tick]
        self._queued = self._queued[len(ready) :]
        return [self._build(truth) for truth in ready]

    def _perception_before(self, tick: int) -> m.Perception | None:
        """The newest perception of a tick before ``tick``; older ones are let go."""
        earlier = [t for t in self._perceptions if t < tick]
        if not earlier:
            return None
        newest = max(earlier)
        for old in earlier:
            if old != newest:
                del self._perceptions[old]
        if self._decoded is None or self._decoded[0] != newest:
            try:
                self._decoded = (newest, codec.decode(m.Perception, self._perceptions[newest]))
            except codec.DecodeError:
                del self._perceptions[newest]
                return self._perception_before(tick)
        return self._decoded[1]

    def _build(self, truth: m.GroundTruth) -> Scene:
        assert self._world is not None
        self.emitted += 1
        perception = self._perception_before(truth.header.tick)
        roles = self._roles.at(truth.header.tick)
        scene = scene_update(self._world, truth, perception, self._fragments, self._pushers, roles)
        return Scene(truth.sim_time_ns, _ENCODER.encode(scene))
