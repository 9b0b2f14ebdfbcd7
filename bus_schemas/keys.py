"""Key expressions. Everything of one run lives under ``pushwatch/<run-id>/``.

The layout groups keys by *who may publish them*, so an ACL can be one rule per process:
``sim/**`` and ``truth/**`` only the simulator, ``agent/<robot>/**`` only that robot.

A run of several teams (a scenario's ``[[teams]]``) gives each team a prefix of its own,
``pushwatch/<run-id>/team/<name>/``, under which lies the whole layout above, the team's
alone: its agents run today's code on their team's RunKeys, and every key expression they
subscribe to begins with that prefix (no wildcard in it), so it matches no key of another
team. A run of one team (a scenario without teams) keeps ``pushwatch/<run-id>/``.
"""

from __future__ import annotations

import re

ROOT = "pushwatch"
_CHUNK = re.compile(r"^[A-Za-z0-9_.-]+$")

# The robots of a table-form scenario (``[robots.watcher]`` …: scenario.LEGACY_TEAM). A run's
# robots are its scenario's team (bus_schemas/team.py): these names are only that team's ids.
WATCHER = "watcher"
PUSHER_LEFT = "pusher_l"  # the paper's q2, at +y of the box's rear edge
PUSHER_RIGHT = "pusher_r"  # the paper's q3, at -y
PUSHERS = (PUSHER_LEFT, PUSHER_RIGHT)
ROBOTS = (WATCHER, PUSHER_LEFT, PUSHER_RIGHT)
SIMULATOR = "sim"
LAUNCHER = "launcher"  # `pushwatch run`: carries out process faults, says so on events/launcher
VIEW = "view"  # `pushwatch view`: the run live in Foxglove; publishes nothing
TEAM_ROOT = "team"  # ``pushwatch/<run-id>/team/<name>/…``: one team's keys in a run of several


def check_chunk(chunk: str) -> str:
    """A run id or robot name must be one plain key chunk (no '/', '*', '$', '?', '#', '@')."""
    if not _CHUNK.match(chunk):
        raise ValueError(f"{chunk!r} is not a valid key chunk (letters, digits, '_', '.', '-')")
    return chunk


def partner_of(pusher: str) -> str:
    return PUSHER_RIGHT if pusher == PUSHER_LEFT else PUSHER_LEFT


class RunKeys:
    """All key expressions of one run, or of one team of a run of several (``team``: its
    name; "" for the one team of a scenario without teams, whose keys are the run's)."""

    def __init__(self, run_id: str, team: str = "") -> None:
        self.run_id = check_chunk(run_id)
        self.team = team if not team else check_chunk(team)
        self.prefix = f"{ROOT}/{run_id}" + (f"/{TEAM_ROOT}/{team}" if team else "")

    # --- published by the simulator
    @property
    def clock(self) -> str:
        return f"{self.prefix}/sim/clock"

    def pose(self, robot: str) -> str:
        return f"{self.prefix}/sim/{robot}/pose"

    def lidar(self, robot: str) -> str:
        return f"{self.prefix}/sim/{robot}/lidar"

    def target(self, robot: str) -> str:
        return f"{self.prefix}/sim/{robot}/target"

    def box_sensing(self, robot: str) -> str:
        return f"{self.prefix}/sim/{robot}/box"

    def end(self, robot: str) -> str:
        """The run is over (an Event, after the verdict): the end that reaches an agent where
        an ACL keeps ``truth/**``, the verdict included, from it (deploy/router-secured.json5
        lets each agent read ``sim/<itself>/*``)."""
        return f"{self.prefix}/sim/{robot}/end"

    @property
    def truth(self) -> str:
        return f"{self.prefix}/truth/state"

    @property
    def disturbance(self) -> str:
        """What the world does that no agent commands (floor friction, pushes, box draws)."""
        return f"{self.prefix}/truth/disturbance"

    @property
    def world(self) -> str:
        return f"{self.prefix}/truth/world"

    @property
    def summary(self) -> str:
        return f"{self.prefix}/truth/summary"

    # --- published by agents
    def command(self, robot: str) -> str:
        return f"{self.prefix}/agent/{robot}/cmd"

    def state(self, robot: str) -> str:
        return f"{self.prefix}/agent/{robot}/state"

    def perception_of(self, watcher: str) -> str:
        """The shared perception the robot ``watcher`` publishes while it watches."""
        return f"{self.prefix}/agent/{watcher}/perception"

    @property
    def perception(self) -> str:
        """The table-form team's watcher's (``agent/watcher/perception``)."""
        return self.perception_of(WATCHER)

    # Role allocation (agents/roles): each robot on its own keys, so an ACL stays one rule per
    # robot; every robot subscribes to all four of every robot (``agent/*/role/*``).
    def role_announce(self, robot: str) -> str:
        return f"{self.prefix}/agent/{robot}/role/announce"

    def role_bid(self, robot: str) -> str:
        return f"{self.prefix}/agent/{robot}/role/bid"

    def role_award(self, robot: str) -> str:
        return f"{self.prefix}/agent/{robot}/role/award"

    def role_renewal(self, robot: str) -> str:
        return f"{self.prefix}/agent/{robot}/role/renewal"

    @property
    def all_roles(self) -> str:
        return f"{self.prefix}/agent/*/role/*"

    # --- anyone
    def events(self, process: str) -> str:
        return f"{self.prefix}/events/{process}"

    @property
    def all_events(self) -> str:
        return f"{self.prefix}/events/*"

    def faults(self, process: str) -> str:
        """Where ``process`` reports each fault injected into what it receives."""
        return f"{self.prefix}/faults/{process}"

    def alive(self, process: str) -> str:
        return f"{self.prefix}/alive/{process}"

    @property
    def all_alive(self) -> str:
        return f"{self.prefix}/alive/*"

    @property
    def everything(self) -> str:
        return f"{self.prefix}/**"


# --- topics: a run's keys as recordings and the live view name them
# A recording or a Foxglove view names a bus key by the key relative to its run's prefix, with
# a leading slash as ROS and Foxglove topics have: ``pushwatch/<run-id>/sim/clock`` is
# ``/sim/clock``. So one layout fits every run; the run id is in the recording's metadata.
# Files written before (topic = the whole key) are told apart by their form: they do not begin
# with a slash. Topics under ``/foxglove/`` are derived channels (the 3D scene), never bus keys,
# so ``foxglove`` is not a first chunk any key under a run prefix may use.
DERIVED_ROOT = "foxglove"


def topic_of(key: str) -> str:
    """The run-independent topic of a bus key: ``pushwatch/r1/agent/pusher_l/cmd`` →
    ``/agent/pusher_l/cmd``. Anything else (a derived channel's topic, a foreign key) is its
    own topic."""
    chunks = key.split("/", 2)
    if len(chunks) == 3 and chunks[0] == ROOT and chunks[1] and chunks[2]:
        return "/" + chunks[2]
    return key


def relative_key(topic: str) -> str | None:
    """The key relative to the run's prefix that a recorded topic stands for, in either form
    (``/sim/clock`` or, in older files, ``pushwatch/<run-id>/sim/clock``): ``sim/clock``. None
    for a derived channel (``/foxglove/…``) or a topic that is no bus key."""
    if topic.startswith("/"):
        rest = topic[1:]
        if not rest or rest.split("/", 1)[0] == DERIVED_ROOT:
            return None
        return rest
    chunks = topic.split("/", 2)
    if len(chunks) == 3 and chunks[0] == ROOT and chunks[1] and chunks[2]:
        return chunks[2]
    return None


def run_id_in_topic(topic: str) -> str | None:
    """The run id an older file's topic carries (``pushwatch/<run-id>/…``); None for a
    run-independent topic."""
    chunks = topic.split("/", 2)
    if len(chunks) == 3 and chunks[0] == ROOT and chunks[1] and chunks[2]:
        return chunks[1]
    return None


def key_of(topic: str, run_id: str) -> str | None:
    """The bus key of a recorded topic (either form) under run ``run_id``:
    ``key_of("/sim/clock", "r2") == "pushwatch/r2/sim/clock"``. None for a derived channel."""
    rel = relative_key(topic)
    return None if rel is None else f"{ROOT}/{check_chunk(run_id)}/{rel}"


def team_of_key(key_rel: str) -> tuple[str, str]:
    """A key relative to the run's prefix as (team, key relative to the team's prefix):
    ``team/a/sim/clock`` → ("a", "sim/clock"); a one-team run's ``sim/clock`` → ("", …)."""
    chunks = key_rel.split("/", 2)
    if len(chunks) == 3 and chunks[0] == TEAM_ROOT and chunks[1]:
        return chunks[1], chunks[2]
    return "", key_rel


def sender_of(key_rel: str) -> str | None:
    """Who publishes on a key (relative to the run's prefix), or None for a key of anyone.

    ``sim/**`` and ``truth/**`` are the simulator's, ``agent/<robot>/**`` that robot's,
    ``events/<p>`` and ``faults/<p>`` process ``p``'s; under a team's prefix
    (``team/<name>/…``) the same.
    """
    chunks = team_of_key(key_rel)[1].split("/")
    if chunks[0] in ("sim", "truth"):
        return SIMULATOR
    if chunks[0] in ("agent", "events", "faults") and len(chunks) > 1:
        return chunks[1]
    return None


def matches(pattern: str, key: str) -> bool:
    """Whether a Zenoh-style key expression matches a concrete key.

    ``*`` matches exactly one chunk, ``**`` any number of chunks (including none), ``$*`` any
    part of a chunk. Enough for filters on recorded keys, with no Zenoh needed to read a file.
    """
    return _match(pattern.split("/"), key.split("/"))


def _match(pattern: list[str], key: list[str]) -> bool:
    if not pattern:
        return not key
    head, rest = pattern[0], pattern[1:]
    if head == "**":
        return any(_match(rest, key[i:]) for i in range(len(key) + 1))
    if not key or not _chunk_matches(head, key[0]):
        return False
    return _match(rest, key[1:])


def _chunk_matches(pattern: str, chunk: str) -> bool:
    if pattern == "*":
        return True
    if "$*" not in pattern:
        return pattern == chunk
    regex = "^" + ".*".join(re.escape(part) for part in pattern.split("$*")) + "$"
    return re.match(regex, chunk) is not None
