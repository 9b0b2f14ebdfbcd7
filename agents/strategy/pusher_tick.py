"""One pusher's whole decision for one control tick: inputs in, wheels, memory and events out.

Everything a pusher decides lives here, fail-safes included, so that the process shell only
gathers inputs and publishes outputs, and the one-process harness runs the very same strategy:

* **own pose withheld** by a fault: the pose it acted on at tick−1, carried on by the wheel
  speeds it commanded then (dead_reckoning.py), stands in for at most
  ``dead_reckoning_ticks`` ticks in a row; the decision is otherwise the normal one;
* **blind tick** (box sensing or clock withheld, or the pose beyond dead reckoning) or the
  **first tick of a restarted pusher** (no history to act on) ⇒ stop, memory unchanged;
* **re-forming**: a partner that came back starts from the initial formation state, and so does
  this pusher at the first decision that sees the partner's new life; both then run the same
  function on the same inputs again and agree without negotiating;
* the **formation decision** (Eqs. (10), (11), (14), (15)) from a *snapshot of tick k−1*: both
  pushers' states of k−1 — the poses they carry, and the perceptions they announce holding —
  and the newest perception that *both* announced (agreement.py), so both pushers decide on the
  same inputs even when each lost different perceptions (while one both hold is fresh; else
  each its own newest), and nobody waits for a message of its own tick. At tick 0 the start
  postures stand in (the paper's constraint 3: they are known);
* **partner states late** (delayed or lost): the formation steps over *every* snapshot tick in
  order, the *confirmed* chain over those whose partner state has come (both pushers step the
  same pairs in the same order), then a *predicted* chain on to tick k−1 with the partner's
  pose carried by the own motion, which drives the wheels and is stepped again from the
  confirmed state at the next tick (snapshots.py). Nothing late: one step, as above;
* **stale perception** (older than ``perception_stale_ticks``) or a **partner gone or stale**
  ⇒ the formation halts (STOP), keeping its avoidance to resume it;
* the **wheels**: the mode's law with formation feedback (pusher.py), from its own pose of tick k;
* **stalled**: the formation's progress watchdog gave up (formation.py): an event saying why;
* **box lost**: a fan that has not seen the box for longer than ``box_lost_ticks`` ⇒ stop, with
  an event when that starts and ends; seen again, it docks (below) and goes on;
* **off contact**: a pusher driving while the box is not at contact distance (touching, or the
  fan's face within ``box_contact_gap_m``) for longer than ``box_lost_ticks`` *docks*: it steers
  straight at the box at full speed (the partner ahead slows by the formation feedback) until
  at contact again, with an event each way; still off contact after 3 × ``box_lost_ticks`` ⇒
  stop, as for a box lost (the fan alone reaches 1 m: pushing on would drive without it);
  not while it re-squares the pair to a spun box (pusher.resquare_turn: its fan sees the yawed
  face, and the turn brings it back to it; the stop parked it behind the box's far end), for
  at most RESQUARE_BUDGET_S in a row;
* **held** (issue 14, the marked hook; vacancy.py decides, the shell passes ``inputs.hold``): a
  pusher role vacant or being taken over ⇒ stop, with an event saying why; the first decision
  after the hold starts from the initial formation state, as the new pusher does.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

from agents.strategy.agreement import (
    NOTHING_HELD,
    HeldPerceptions,
    PerceptionChoice,
    perception_tick_to_use,
)
from agents.strategy.dead_reckoning import dead_reckoned
from agents.strategy.formation import FormationState, formation_step, initial_formation_state
from agents.strategy.geometry import Pose
from agents.strategy.mapping import PerceptionView
from agents.strategy.modes import Mode
from agents.strategy.pusher import (
    AGAINST_TURN_BUDGET_S,
    RESQUARE_BUDGET_S,
    box_gap_m,
    box_lost,
    box_seen,
    dock_wheels,
    is_stale,
    pusher_wheels,
    resquare_turn,
    turns_against,
)
from agents.strategy.snapshots import (
    PairModel,
    Snapshot,
    StateRecord,
    model_pair,
    placed,
    snapshot_plan,
)
from agents.strategy.vacancy import HOLD_EVENT, REFORM_EVENT, Hold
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
    control_hz: int = 10  # the run's control rate (SimSpec.control_hz): the watchdog counts ticks
    # How much the map's edges may still move, from the sensors' noise (mapping.map_allowance_m):
    # the planner decides pass-or-go-round with it to spare.
    map_allowance_m: float = 0.0
    # The pose heading noise (NoiseSpec.pose_sigma_rad): Eq. (15)'s reversal hysteresis.
    heading_sigma_rad: float = 0.0
    # Tests only: False disables the box-lost fail safe, so that the fault hunt has a known
    # failure to find (pushwatch/nodes/test_only.py; no scenario or option can set it).
    box_lost_stop: bool = True
    # Test only, like box_lost_stop: False decides from the own newest perception, not the one
    # both pushers hold (agents/strategy/agreement.py), as the team did before it agreed.
    agreed_perception: bool = True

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
    # It has decided from a perception both pushers held (agreement.py: only then may it fall
    # back to its own newest perception when none both hold is fresh).
    agreed_before: bool = False
    # The confirmed chain (snapshots.py); ``formation`` and ``agreed_before`` are the predicted
    # one's, which the wheels follow. None: a fresh memory, confirmed as it is through tick−2.
    confirmed: Decided | None = None
    # The pose its last decision acted on (measured or dead-reckoned), the wheels it commanded
    # then, and how many of the ticks in a row up to it had no measured pose.
    acted_pose: TimedPose | None = None
    acted_wheels: WheelSpeeds = STOPPED
    blind_ticks: int = 0
    contact_tick: int | None = None  # the last tick the box was at contact distance
    docking: bool = False
    held: str = ""  # why it holds the formation for a pusher role's takeover ("": it does not)
    # Ticks of the current mode in which a re-centring turn went against its tracking turn
    # (pusher.AGAINST_TURN_BUDGET_S).
    against_ticks: int = 0
    # Ticks in a row it has re-squared to a spun box with the off-contact clock held
    # (pusher.RESQUARE_BUDGET_S bounds them).
    resquare_ticks: int = 0


def initial_pusher_memory(config: PusherConfig) -> PusherMemory:
    return PusherMemory(formation=config.initial_formation())


@dataclass(frozen=True, slots=True)
class Decided:
    """The formation after stepping the snapshot of ``tick`` (and every one before)."""

    tick: int
    formation: FormationState
    agreed_before: bool = False
    perception_tick: int | None = None  # the perception the last step decided from


# A partner state missing this long after its tick is taken as lost (snapshots.py): longer than
# the state delays the team is meant to survive (the hunt's survivable space: 3 ticks and
# jitter), short because each tick until then steps the snapshots since again, predicted.
LATE_STATE_WAIT_S = 0.5


@dataclass(frozen=True, slots=True)
class TimedPose:
    """A pose and the tick it was measured at."""

    tick: int
    pose: Pose


@dataclass(frozen=True, slots=True)
class PusherInputs:
    """Everything a pusher knows at ``tick``.

    ``own`` and ``box`` are this tick's readings, None when a fault withheld one of them (or
    the clock): the tick is blind. ``own_previous`` is the pose its own state of tick−1 carried
    (None if it has none), ``partner`` the pose in the partner's newest state at or before
    tick−1 and that state's tick, ``partner_gone`` whether the partner's liveliness was lost.
    ``partner_returns`` counts the partner's restarts, ``partner_new_life`` is true once a state
    of the partner's new life for tick−1 has arrived. ``perceptions`` are the perceptions this
    pusher holds, by the watcher's tick; ``own_held`` what its own state of tick−1 announced
    holding, ``partner_held`` what the partner's state (of ``partner.tick``) announced (None if
    no state). ``joined_tick`` is the first tick this pusher handled (it may start off the box).
    ``own_states`` and ``partner_states`` are the states of earlier ticks, by tick, as far as
    held (the partner's: those that came; the newest STATE_RECORD_TICKS are enough): what the
    formation steps over when the partner's states come late (snapshots.py). The fields of
    tick−1 above win over them.
    """

    tick: int
    own: Pose | None
    box: BoxSensing | None
    own_previous: Pose | None
    partner: TimedPose | None
    partner_gone: bool
    joined_tick: int
    perceptions: Mapping[int, PerceptionView] = field(default_factory=dict)
    own_held: HeldPerceptions = NOTHING_HELD
    partner_held: HeldPerceptions | None = None
    rejoining: bool = False  # the first tick of a restarted (or late) pusher
    partner_returns: int = 0
    partner_new_life: bool = False
    own_states: Mapping[int, StateRecord] = field(default_factory=dict)
    partner_states: Mapping[int, StateRecord] = field(default_factory=dict)
    hold: Hold | None = None  # issue 14: hold for a pusher role's takeover (vacancy.py)


STALLED_EVENT = "formation_stalled"  # the event kind the run's report keys its stall on


@dataclass(frozen=True, slots=True)
class PusherEvent:
    kind: str  # "box_lost" | "box_found" | STALLED_EVENT | HOLD_EVENT | REFORM_EVENT | ...
    detail: str


@dataclass(frozen=True, slots=True)
class PusherOutput:
    memory: PusherMemory
    wheels: WheelSpeeds
    events: tuple[PusherEvent, ...] = ()
    perception_tick: int | None = None  # the perception the decision used (None: none)


def own_pose_estimate(config: PusherConfig, memory: PusherMemory, tick: int) -> Pose | None:
    """Its own pose at ``tick`` dead-reckoned from its decision of tick−1, or None: no decision
    at tick−1 to carry on (it stopped blind, or restarted), or already ``dead_reckoning_ticks``
    ticks in a row without a measured pose. The process shell publishes it in its state too."""
    last = memory.acted_pose
    if last is None or last.tick != tick - 1:
        return None
    if memory.blind_ticks >= config.params.dead_reckoning_ticks:
        return None
    return dead_reckoned(last.pose, memory.acted_wheels, config.robot, 1.0 / config.control_hz)


def pusher_tick(config: PusherConfig, inputs: PusherInputs, memory: PusherMemory) -> PusherOutput:
    """The pusher's decision at ``inputs.tick`` (see the module docstring for every rule)."""
    if inputs.box is None or inputs.rejoining:
        return PusherOutput(memory, STOPPED)
    own, blind_ticks = inputs.own, 0
    if own is None:
        own = own_pose_estimate(config, memory, inputs.tick)
        if own is None:
            return PusherOutput(memory, STOPPED)
        blind_ticks = memory.blind_ticks + 1
    # --- issue 14 hook: a pusher role vacant or being taken over (vacancy.py) ---
    if inputs.hold is not None and inputs.hold.holding:
        return _held(config, inputs, memory, TimedPose(inputs.tick, own), blind_ticks)
    memory, reformed = _after_hold(config, memory)
    # --- end of the hook ---
    memory = _reformed(config, inputs, memory)
    confirmed, acting, partner = decide(config, inputs, memory)
    formation = acting.formation
    # The re-centring turn's budget against a tracking turn: counted afresh in each mode.
    against_ticks = memory.against_ticks if formation.mode is memory.formation.mode else 0
    against_ok = against_ticks < AGAINST_TURN_BUDGET_S * config.control_hz
    wheels = pusher_wheels(
        formation, config.side, own, partner, inputs.box, config.params, config.robot,
        config.box, against_ok,
    )  # fmt: skip
    against_ticks += against_ok and turns_against(
        formation, config.side, inputs.box, config.params, config.robot, config.box
    )
    stalled = _stalled(memory.formation, formation)
    decided = replace(
        memory, formation=formation, agreed_before=acting.agreed_before, confirmed=confirmed
    )
    memory, events = _box_watch(config.params, inputs, inputs.box, decided)
    events = reformed + stalled + events
    memory, wheels, docked = _contact_watch(config, inputs, memory, wheels)
    events = events + docked
    stop = memory.box_lost and config.box_lost_stop
    wheels = STOPPED if stop else wheels
    acted = TimedPose(inputs.tick, own)
    memory = replace(
        memory,
        acted_pose=acted,
        acted_wheels=wheels,
        blind_ticks=blind_ticks,
        against_ticks=against_ticks,
    )
    return PusherOutput(memory, wheels, events, acting.perception_tick)


def decide(
    config: PusherConfig, inputs: PusherInputs, memory: PusherMemory
) -> tuple[Decided, Decided, Pose]:
    """The formation decision at ``inputs.tick`` (snapshots.py): the confirmed chain stepped
    over the snapshots now settled, the predicted one on from it to tick−1 (the same when
    nothing is late), and the partner's pose in the last snapshot."""
    confirmed = memory.confirmed or Decided(inputs.tick - 2, memory.formation, memory.agreed_before)
    plan = snapshot_plan(
        inputs.tick, confirmed.tick, own_records(config, inputs), partner_records(config, inputs),
        wait_ticks=_wait_ticks(config),
        stale_ticks=config.params.partner_stale_ticks, partner_gone=inputs.partner_gone,
    )  # fmt: skip
    decided, model, partner = confirmed, None, config.partner_start()
    for index, snap in enumerate(plan.confirm + plan.predict):
        partner, model = _partner_pose(config, inputs, snap, decided.formation, model)
        decided = _step(config, decided, snap, partner, inputs.perceptions)
        if index == len(plan.confirm) - 1:
            confirmed = decided
    return confirmed, decided, partner


def _wait_ticks(config: PusherConfig) -> int:
    return max(1, round(LATE_STATE_WAIT_S * config.control_hz))


def _partner_pose(
    config: PusherConfig,
    inputs: PusherInputs,
    snap: Snapshot,
    formation: FormationState,
    model: PairModel | None,
) -> tuple[Pose, PairModel | None]:
    """The partner's pose in ``snap``: its own state's, or predicted by the pair's model from
    its newest state before (snapshots.model_pair), placed on this pusher's pose; the model as
    carried on. Nothing heard of it: its start posture (the formation halts anyway)."""
    if snap.partner is None:
        return config.partner_start(), None
    if snap.partner_current:
        return snap.partner.pose, None
    if snap.own_then is None:
        return snap.partner.pose, None  # the own pose of its tick is not known: as it came
    if snap.tick - snap.partner_tick > _wait_ticks(config):
        # Silent for longer than a late state may be: frozen or cut off, its robot stops at its
        # drivers' timeout (0.5 s, sim/drivers.py) instead of going on as the law would. As it
        # last said, then: the formation feedback sees it fall behind and slows this one (a
        # modelled partner driving on had this one push alone: pusher_freeze 0.8 -> 15 mm).
        return snap.partner.pose, None
    if model is None or model.since != snap.partner_tick:
        model = PairModel(snap.partner_tick, snap.partner_tick, snap.own_then, snap.partner.pose)
    model = model_pair(
        model, snap.tick, formation, config.side, inputs.box, config.params, config.robot,
        config.box, 1.0 / config.control_hz,
    )  # fmt: skip
    return placed(model, snap.own), model


def _step(
    config: PusherConfig,
    decided: Decided,
    snap: Snapshot,
    partner: Pose,
    perceptions: Mapping[int, PerceptionView],
) -> Decided:
    """One formation step on the snapshot of ``snap.tick``, deciding tick ``snap.tick + 1``."""
    tick = snap.tick + 1
    held = None if snap.partner is None else snap.partner.held
    choice = perception_tick_to_use(
        tick, snap.own_held, held, snap.partner_current,
        config.params.perception_stale_ticks, decided.agreed_before,
    )  # fmt: skip
    if not config.agreed_perception:  # the test-only weakened team
        newest = snap.own_held.newest_tick
        choice = PerceptionChoice(newest if newest >= 0 else None, False)
    perception = usable_perception(config.params, tick, choice.tick, perceptions)
    left, right = (snap.own, partner) if config.side == "left" else (partner, snap.own)
    formation = formation_step(
        decided.formation, left, right, perception, config.params, config.robot, config.box,
        partner_ok=snap.partner_ok, control_dt_s=1.0 / config.control_hz,
        map_allowance_m=config.map_allowance_m, heading_sigma_rad=config.heading_sigma_rad,
    )  # fmt: skip
    agreed = decided.agreed_before or choice.agreed
    return Decided(snap.tick, formation, agreed, choice.tick)


def own_records(config: PusherConfig, inputs: PusherInputs) -> Mapping[int, StateRecord]:
    """Its own states by tick: the earlier ones, that of tick−1 (its start posture when it
    has no pose of its own yet), and at a run's start the start posture as of tick −1."""
    own = inputs.own_previous if inputs.own_previous is not None else config.own_start()
    records = dict(inputs.own_states)
    if _from_the_start(inputs):
        records[-1] = StateRecord(config.own_start(), NOTHING_HELD)
    records[inputs.tick - 1] = StateRecord(own, inputs.own_held)
    return records


def partner_records(config: PusherConfig, inputs: PusherInputs) -> Mapping[int, StateRecord]:
    """The partner's states by tick: the earlier ones held and its newest; at a run's start,
    before any has come, its start posture as of tick −1 (the paper's constraint 3: the start
    postures are known), so that both start at the same tick whatever the delays."""
    records = dict(inputs.partner_states)
    if inputs.partner is not None:
        held = inputs.partner_held if inputs.partner_held is not None else NOTHING_HELD
        records[inputs.partner.tick] = StateRecord(inputs.partner.pose, held)
    elif _from_the_start(inputs):
        records[-1] = StateRecord(config.partner_start(), NOTHING_HELD)
    return records


def _from_the_start(inputs: PusherInputs) -> bool:
    """Both pushers are where the run started them: this one joined at tick 0, the partner
    has not restarted."""
    return inputs.joined_tick == 0 and inputs.partner_returns == 0


def _stalled(before: FormationState, after: FormationState) -> tuple[PusherEvent, ...]:
    """An event when the progress watchdog stops the formation for good (it says why)."""
    if after.mode is Mode.STALLED and before.mode is not Mode.STALLED:
        return (PusherEvent(STALLED_EVENT, after.stall_reason),)
    return ()


def usable_perception(
    params: StrategyParams,
    tick: int,
    perception_tick: int | None,
    perceptions: Mapping[int, PerceptionView],
) -> PerceptionView | None:
    """The perception of ``perception_tick`` if it is held, fresh enough at ``tick`` (counted
    from tick−1, the snapshot's) and has a destination, else None (halt)."""
    if perception_tick is None or is_stale(
        tick - 1, perception_tick, params.perception_stale_ticks
    ):
        return None
    view = perceptions.get(perception_tick)
    return view if view is not None and view.destination is not None else None


def _reformed(config: PusherConfig, inputs: PusherInputs, memory: PusherMemory) -> PusherMemory:
    """The initial formation again, at the first decision that sees a restarted partner's new
    life (its state of tick−1)."""
    if inputs.partner_returns == memory.synced_returns or not inputs.partner_new_life:
        return memory
    return replace(
        memory,
        formation=config.initial_formation(),
        synced_returns=inputs.partner_returns,
        agreed_before=False,  # the pair starts again from a perception both hold
        confirmed=None,  # from the snapshot of tick−1 on, the partner's new life's first
    )


# ---------------------------------------------------------------------- issue 14: the hold


def _held(
    config: PusherConfig,
    inputs: PusherInputs,
    memory: PusherMemory,
    acted: TimedPose,
    blind_ticks: int,
) -> PusherOutput:
    """Holding the formation (vacancy.py): wheels 0, an event when the hold starts or its reason
    changes; it keeps watching the box, so that the box-lost and contact watches go on from
    where it stands when the hold ends."""
    assert inputs.box is not None and inputs.hold is not None
    reason = inputs.hold.reason
    memory, events = _box_watch(config.params, inputs, inputs.box, memory)
    if at_contact(inputs.box, config.params, config.robot):
        memory = replace(memory, contact_tick=inputs.tick)
    if reason != memory.held:
        events = (PusherEvent(HOLD_EVENT, reason), *events)
    memory = replace(
        memory, held=reason, acted_pose=acted, acted_wheels=STOPPED, blind_ticks=blind_ticks
    )
    return PusherOutput(memory, STOPPED, events)


def _after_hold(
    config: PusherConfig, memory: PusherMemory
) -> tuple[PusherMemory, tuple[PusherEvent, ...]]:
    """The first decision after a hold starts from the initial formation state, as the new
    pusher does: the pair re-forms as after a partner's restart (_reformed)."""
    if not memory.held:
        return memory, ()
    memory = replace(
        memory, formation=config.initial_formation(), agreed_before=False, held="", docking=False
    )
    return memory, (PusherEvent(REFORM_EVENT, "every pusher role held at the box"),)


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


def at_contact(view: BoxSensing, params: StrategyParams, robot: RobotParams) -> bool:
    """Touching the box, or the fan puts its face within ``box_contact_gap_m``."""
    gap = box_gap_m(view, robot.radius_m)
    return view.in_contact or (gap is not None and gap <= params.box_contact_gap_m)


def _resquaring(config: PusherConfig, memory: PusherMemory, view: BoxSensing) -> bool:
    """The wheels re-square the pair to a spun box (pusher.resquare_turn; none without
    formation feedback, the paper's open loop)."""
    if config.params.formation_gain <= 0.0:
        return False
    return resquare_turn(memory.formation.mode, view, config.params, config.robot) is not None


def _contact_watch(
    config: PusherConfig, inputs: PusherInputs, memory: PusherMemory, wheels: WheelSpeeds
) -> tuple[PusherMemory, WheelSpeeds, tuple[PusherEvent, ...]]:
    """Docking again when a driving pusher is off contact for long, stopping when for too long
    (see the module docstring); the wheels it drives and an event when docking starts/ends."""
    params, view, tick = config.params, inputs.box, inputs.tick
    assert view is not None
    resquare_ticks = memory.resquare_ticks + 1 if _resquaring(config, memory, view) else 0
    memory = replace(memory, resquare_ticks=resquare_ticks)
    if 0 < resquare_ticks <= RESQUARE_BUDGET_S * config.control_hz:  # following the spun face
        return replace(memory, contact_tick=tick, docking=False), wheels, ()
    if at_contact(view, params, config.robot):
        events = (PusherEvent("box_docked", "at the box again"),) if memory.docking else ()
        return replace(memory, contact_tick=tick, docking=False), wheels, events
    since = memory.contact_tick if memory.contact_tick is not None else inputs.joined_tick
    away = tick - since
    if wheels == STOPPED or away <= params.box_lost_ticks:
        return memory, wheels, ()
    if away > 3 * params.box_lost_ticks or not box_seen(view):
        lost = (
            () if memory.box_lost else (PusherEvent("box_lost", f"off contact since tick {since}"),)
        )
        return replace(memory, box_lost=True, docking=False), wheels, lost
    events = (
        () if memory.docking else (PusherEvent("box_docking", f"off contact since tick {since}"),)
    )
    return replace(memory, docking=True), dock_wheels(view, config.robot), events
