"""The pusher-watcher strategy of the paper as pure functions: no I/O, no clock, no randomness.

Inputs in (the contract's readings — poses, scans, sightings, box sensing — the shared
perception, parameters), wheel speeds and the next immutable memory out. Each agent's whole
decision for one tick is one function, ``watcher_tick`` and ``pusher_tick``, fail-safes
included: the process shells (pushwatch/nodes) only gather inputs and publish outputs, and the
one-process harness calls the same two functions. Modules:

* ``geometry``  — Point, Pose (the contract's Point and Pose2), frame transforms, the virtual robot;
* ``wheels``    — Eq. (5), the turning laws (Eq. (13) as printed, rigid pivot, common centre),
  Eq. (16);
* ``mapping``   — the watcher's obstacle map and destination estimate; the shared PerceptionView;
* ``clusters``  — obstacle points grouped into obstacles;
* ``modes``     — the mode enums and the transition tables;
* ``formation`` — the pushers' shared decision, Eqs. (10), (11), (14), (15);
* ``pusher``    — one pusher's wheels with formation feedback; staleness;
* ``watcher``   — Eqs. (6)–(9) and (12);
* ``agreement`` — which perception both pushers decide from, when each may have lost some;
* ``snapshots`` — which snapshots the formation steps over, also when partner states are late;
* ``k_pushers`` — k ≥ 2 pushers: the slots, a pusher between the outer two;
* ``pusher_tick``, ``watcher_tick`` — one agent's whole tick.
* ``routes``, ``takeover``, ``vacancy``, ``watcher_takeover`` — taking a role over (issue 14):
  a spare's route and docking at a vacant pusher side, the formation's hold meanwhile, a new
  watcher that drives ahead and maps again.
"""

from agents.strategy.agreement import (
    HELD_WINDOW_TICKS,
    NOTHING_HELD,
    HeldPerceptions,
    agreed_perception_tick,
    held_perceptions,
    perception_tick_to_use,
)
from agents.strategy.clusters import cluster_points
from agents.strategy.coverage import CoverageView, coverage_message, coverage_view
from agents.strategy.formation import (
    Avoidance,
    FormationState,
    formation_step,
    initial_formation_state,
)
from agents.strategy.geometry import Point, Pose, to_local, to_world, virtual_robot
from agents.strategy.mapping import (
    DestinationEstimate,
    ObstacleMap,
    PerceptionView,
    map_allowance_m,
)
from agents.strategy.modes import Event, Mode, WatcherMode
from agents.strategy.pusher import (
    box_lost,
    box_seen,
    is_stale,
    partner_stale,
    perception_stale,
    pusher_wheels,
)
from agents.strategy.pusher_tick import (
    PeerInputs,
    PusherConfig,
    PusherEvent,
    PusherInputs,
    PusherMemory,
    PusherOutput,
    TimedPose,
    initial_pusher_memory,
    own_pose_estimate,
    pusher_tick,
)
from agents.strategy.snapshots import STATE_RECORD_TICKS, StateRecord
from agents.strategy.watcher import (
    WatcherMemory,
    initial_watcher_memory,
    watcher_perceive,
    watcher_perception,
    watcher_step,
)
from agents.strategy.watcher_tick import (
    WatcherConfig,
    WatcherOutput,
    WatcherReadings,
    watcher_tick,
)
from agents.strategy.wheels import PusherSide, Turn, WheelSpeeds, satisfies_eq5
from bus_schemas.geometry import wrap_angle

__all__ = [
    "HELD_WINDOW_TICKS",
    "NOTHING_HELD",
    "STATE_RECORD_TICKS",
    "Avoidance",
    "CoverageView",
    "DestinationEstimate",
    "Event",
    "FormationState",
    "HeldPerceptions",
    "Mode",
    "ObstacleMap",
    "PeerInputs",
    "PerceptionView",
    "Point",
    "Pose",
    "PusherConfig",
    "PusherEvent",
    "PusherInputs",
    "PusherMemory",
    "PusherOutput",
    "PusherSide",
    "StateRecord",
    "TimedPose",
    "Turn",
    "WatcherConfig",
    "WatcherMemory",
    "WatcherMode",
    "WatcherOutput",
    "WatcherReadings",
    "WheelSpeeds",
    "agreed_perception_tick",
    "box_lost",
    "box_seen",
    "cluster_points",
    "coverage_message",
    "coverage_view",
    "formation_step",
    "held_perceptions",
    "initial_formation_state",
    "initial_pusher_memory",
    "initial_watcher_memory",
    "is_stale",
    "map_allowance_m",
    "own_pose_estimate",
    "partner_stale",
    "perception_stale",
    "perception_tick_to_use",
    "pusher_tick",
    "pusher_wheels",
    "satisfies_eq5",
    "to_local",
    "to_world",
    "virtual_robot",
    "watcher_perceive",
    "watcher_perception",
    "watcher_step",
    "watcher_tick",
    "wrap_angle",
]
