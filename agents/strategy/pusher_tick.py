"""One pusher's whole decision for one control tick: inputs in, wheels, memory and events out.

Everything a pusher decides lives here, fail-safes included, so that the process shell only
gathers inputs and publishes outputs, and the one-process harness runs the very same strategy:

* **blind tick** (own pose, box sensing or clock of this tick withheld by a fault) or the
  **first tick of a restarted pusher** (no history to act on) ⇒ stop, memory unchanged;
* **re-forming**: a partner that came back starts from the initial formation state, and so does
  this pusher at the first decision that sees the partner's new life; both then run the same
  function on the same inputs again and agree without negotiating;
* the **formation decision** (Eqs. (10), (11), (14), (15)) from a *snapshot of tick k−1*: both
  pushers' poses of k−1 and the watcher's perception of k−1, so both pushers decide on the same
  inputs and nobody waits for a message of its own tick. At tick 0 the start postures stand in
  (the paper's constraint 3: they are known);
* **stale perception** (older than ``perception_stale_ticks``) or a **partner gone or stale**
  ⇒ the formation halts (STOP), keeping its avoidance to resume it;
* the **wheels**: the mode's law with formation feedback (pusher.py), from its own pose of tick k;
* **box lost**: a fan that has not seen the box for longer than ``box_lost_ticks`` ⇒ stop, with
  an event when that starts and ends.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from agents.strategy.formation import FormationState, formation_step, initial_formation_state
from agents.strategy.geometry import Pose
from agents.strategy.mapping import PerceptionView
from agents.strategy.pusher import box_lost, box_seen, is_stale, pusher_wheels
from agents.strategy.wheels import STOPPED, PusherSide, WheelSpeeds
from bus_schemas.messages import BoxSensing
from bus_schemas.scenario import BoxSpec, RobotParams, StrategyParams


@dataclass(frozen=True, slots=True)
class PusherConfig:
    """What does not change during a run: which side, the start postures, the parameters."""

    side: PusherSide
    start_left: Pose
    start_right: Pose
    params: StrategyParams
    robot: RobotParams
    box: BoxSpec
    # Tests only: False disables the box-lost fail safe, so that the fault hunt has a known
    # failure to find (pushwatch/nodes/test_only.py; no scenario or option can set it).
    box_lost_stop: bool = True

    def initial_formation(self) -> FormationState:
        return initial_formation_state(self.start_left, self.start_right)

    def own_start(self) -> Pose:
        return self.start_left if self.side == "left" else self.start_right

    def partner_start(self) -> Pose:
        return self.start_right if self.side == "left" else self.start_left


@dataclass(frozen=True, slots=True)
class PusherMemory:
    """What a pusher carries from one tick to the next."""

    formation: FormationState
    box_seen_tick: int | None = None  # the last tick its fan saw the box
    box_lost: bool = False
    synced_returns: int = 0  # the partner's restarts this pusher has re-formed with


def initial_pusher_memory(config: PusherConfig) -> PusherMemory:
    return PusherMemory(formation=config.initial_formation())


@dataclass(frozen=True, slots=True)
class TimedPose:
    """A pose and the tick it was measured at."""

    tick: int
    pose: Pose


@dataclass(frozen=True, slots=True)
class PusherInputs:
    """Everything a pusher knows at ``tick``.

    ``own`` and ``box`` are this tick's readings, None when a fault withheld one of them (or
    the clock): the tick is blind. ``own_previous`` is its own pose of tick−1 (None if it has
    none), ``partner`` the partner's newest pose at or before tick−1 and when it was taken,
    ``partner_gone`` whether the partner's liveliness was lost. ``partner_returns`` counts the
    partner's restarts, ``partner_new_life`` is true once a state of the partner's new life for
    tick−1 has arrived. ``perception`` is the newest at or before tick−1 and its tick (None if
    none yet); ``joined_tick`` the first tick this pusher handled (it may start off the box).
    """

    tick: int
    own: Pose | None
    box: BoxSensing | None
    own_previous: Pose | None
    partner: TimedPose | None
    partner_gone: bool
    perception: PerceptionView | None
    perception_tick: int | None
    joined_tick: int
    rejoining: bool = False  # the first tick of a restarted (or late) pusher
    partner_returns: int = 0
    partner_new_life: bool = False


@dataclass(frozen=True, slots=True)
class PusherEvent:
    kind: str  # "box_lost" | "box_found"
    detail: str


@dataclass(frozen=True, slots=True)
class PusherOutput:
    memory: PusherMemory
    wheels: WheelSpeeds
    events: tuple[PusherEvent, ...] = ()


def pusher_tick(config: PusherConfig, inputs: PusherInputs, memory: PusherMemory) -> PusherOutput:
    """The pusher's decision at ``inputs.tick`` (see the module docstring for every rule)."""
    if inputs.own is None or inputs.box is None or inputs.rejoining:
        return PusherOutput(memory, STOPPED)
    memory = _reformed(config, inputs, memory)
    left, right, partner_ok = snapshot(config, inputs)
    perception = usable_perception(config.params, inputs)
    formation = formation_step(
        memory.formation, left, right, perception, config.params, config.robot, config.box,
        partner_ok=partner_ok,
    )  # fmt: skip
    partner = right if config.side == "left" else left
    wheels = pusher_wheels(
        formation, config.side, inputs.own, partner, inputs.box, config.params, config.robot,
        config.box,
    )  # fmt: skip
    memory, events = _box_watch(
        config.params, inputs, inputs.box, replace(memory, formation=formation)
    )
    stop = memory.box_lost and config.box_lost_stop
    return PusherOutput(memory, STOPPED if stop else wheels, events)


def snapshot(config: PusherConfig, inputs: PusherInputs) -> tuple[Pose, Pose, bool]:
    """Both pushers' poses of tick−1 (left, right) and whether the partner's is fresh.

    At tick 0 the start postures stand in; a missing own pose of tick−1 too.
    """
    own, partner = config.own_start(), config.partner_start()
    fresh = inputs.tick == 0
    if inputs.tick > 0:
        if inputs.own_previous is not None:
            own = inputs.own_previous
        if inputs.partner is not None:
            partner = inputs.partner.pose
            limit = config.params.partner_stale_ticks
            fresh = not inputs.partner_gone and not is_stale(
                inputs.tick - 1, inputs.partner.tick, limit
            )
    return (own, partner, fresh) if config.side == "left" else (partner, own, fresh)


def usable_perception(params: StrategyParams, inputs: PusherInputs) -> PerceptionView | None:
    """The perception of tick−1 if it is fresh enough and has a destination, else None (halt)."""
    if inputs.perception is None or is_stale(
        inputs.tick - 1, inputs.perception_tick, params.perception_stale_ticks
    ):
        return None
    return inputs.perception if inputs.perception.destination is not None else None


def _reformed(config: PusherConfig, inputs: PusherInputs, memory: PusherMemory) -> PusherMemory:
    """The initial formation again, at the first decision that sees a restarted partner's new
    life (its state of tick−1)."""
    if inputs.partner_returns == memory.synced_returns or not inputs.partner_new_life:
        return memory
    return replace(
        memory, formation=config.initial_formation(), synced_returns=inputs.partner_returns
    )


def _box_watch(
    params: StrategyParams, inputs: PusherInputs, view: BoxSensing, memory: PusherMemory
) -> tuple[PusherMemory, tuple[PusherEvent, ...]]:
    """The box-lost fail safe, with an event each time it starts or ends."""
    seen_tick = inputs.tick if box_seen(view) else memory.box_seen_tick
    # Never seen yet: counted from the tick this pusher joined (it may start off the box).
    since = seen_tick if seen_tick is not None else inputs.joined_tick
    lost = box_lost(inputs.tick, since, params)
    events: tuple[PusherEvent, ...] = ()
    if lost != memory.box_lost:
        events = (
            (PusherEvent("box_lost", f"not seen since tick {since}"),)
            if lost
            else (PusherEvent("box_found", "box seen again"),)
        )
    return replace(memory, box_seen_tick=seen_tick, box_lost=lost), events
