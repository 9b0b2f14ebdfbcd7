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
  after the hold starts from the initial formation state, as the new pusher does;
* **no watcher, no spare** (issue 14; the shell passes ``inputs.no_watcher`` while the watcher
  role is unfilled: agents/roles/unfilled.py): the last perception both hold stands beyond the
  stale limit while degraded.py's verdict says the way ahead is clear, mapped, the target
  static and the map young enough; else the formation halts, with a ``formation_stalled``
  event saying why (the run's ``stall``), and a ``degraded_go`` event when it may go on again;
  a stop held ``FINAL_STOP_S`` with no go between is announced once more, ``stopped_for_good``
  (degraded.py says why it cannot undo itself; the simulator ends the run on it);
* **stalled for good**: a watchdog stall (STALLED) that has stood ``FINAL_STOP_S`` is announced
  once more, ``stalled_for_good``, with the stall's reason; the simulator ends the run on it
  once every pusher said so (the stall cannot undo itself; no watcher is needed to say so).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace

from agents.strategy.agreement import (
    NOTHING_HELD,
    HeldPerceptions,
    PerceptionChoice,
    perception_tick_to_use,
)
from agents.strategy.dead_reckoning import dead_reckoned
from agents.strategy.degraded import PREFIX as DEGRADED_PREFIX
from agents.strategy.degraded import (
    DegradedVerdict,
    LastWatch,
    degraded_verdict,
    final_stop_ticks,
)
from agents.strategy.formation import FormationState, formation_step, initial_formation_state
from agents.strategy.geometry import Pose
from agents.strategy.k_pushers import inner_pusher_wheels, station_error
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
    STATE_RECORD_TICKS,
    PairModel,
    Snapshot,
    StateRecord,
    model_pair,
    placed,
    predicted_pose,
    snapshot_plan,
)
from agents.strategy.vacancy import HOLD_EVENT, REFORM_EVENT, Hold
from agents.strategy.wheels import STOPPED, PusherSide, WheelSpeeds, station_offset_m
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
    # k > 2 pushers (k_pushers.py): the start postures of pusher 2 … k−1, from the left
    # (start_left and start_right are pusher 1's and pusher k's), and this pusher's slot
    # (0: the outer one of ``side``; 2 … k−1: one between, whose partner is pusher 1).
    between_starts: tuple[Pose, ...] = ()
    slot: int = 0

    def initial_formation(self) -> FormationState:
        return initial_formation_state(self.start_left, self.start_right)

    @property
    def pushers(self) -> int:
        return 2 + len(self.between_starts)

    @property
    def own_slot(self) -> int:
        if self.slot:
            return self.slot
        return 1 if self.side == "left" else self.pushers

    @property
    def partner_slot(self) -> int:
        """The other outer pusher for an outer one (the pair of the paper), pusher 1 for one
        between them: the pusher whose states the snapshots are keyed on."""
        return self.pushers if self.own_slot == 1 else 1

    @property
    def outer(self) -> bool:
        return self.own_slot in (1, self.pushers)

    def start_of(self, slot: int) -> Pose:
        if slot == 1:
            return self.start_left
        if slot == self.pushers:
            return self.start_right
        return self.between_starts[slot - 2]

    def own_start(self) -> Pose:
        return self.start_of(self.own_slot)

    def partner_start(self) -> Pose:
        return self.start_of(self.partner_slot)

    def peer_slots(self) -> tuple[int, ...]:
        """The slots of the pushers other than this one and its partner (k > 2)."""
        return tuple(
            i for i in range(1, self.pushers + 1) if i not in (self.own_slot, self.partner_slot)
        )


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
    # The last tick it stood of its own accord off contact — held, or stopped by the
    # formation —, not by the box-lost stop; a blind tick (no decision: memory unchanged) is
    # one too, told by the gap it leaves before this tick's decision (_driven_since). The
    # off-contact clock counts only ticks it drove since, so a pusher cut off while the others
    # pushed on docks again when it hears again, not "box lost" by the ticks it stood.
    stood_tick: int | None = None
    docking: bool = False
    held: str = ""  # why it holds the formation for a pusher role's takeover ("": it does not)
    # Ticks of the current mode in which a re-centring turn went against its tracking turn
    # (pusher.AGAINST_TURN_BUDGET_S).
    against_ticks: int = 0
    # Ticks in a row it has re-squared to a spun box with the off-contact clock held
    # (pusher.RESQUARE_BUDGET_S bounds them).
    resquare_ticks: int = 0
    # No watcher, no spare: whether the last verdict let it go on (None: not degraded), and
    # for how many decisions in a row it has said stop, and why it said so first.
    degraded_go: bool | None = None
    degraded_stops: int = 0
    degraded_why: str = ""
    # Decisions in a row its formation has stood stalled by the progress watchdog (STALLED, or
    # a fail-safe STOP that resumes into it): STALLED_FOR_GOOD_EVENT once FINAL_STOP_S long.
    stalled_ticks: int = 0


def initial_pusher_memory(config: PusherConfig) -> PusherMemory:
    return PusherMemory(formation=config.initial_formation())


@dataclass(frozen=True, slots=True)
class Decided:
    """The formation after stepping the snapshot of ``tick`` (and every one before)."""

    tick: int
    formation: FormationState
    agreed_before: bool = False
    perception_tick: int | None = None  # the perception the last step decided from
    verdict: DegradedVerdict | None = None  # no watcher, no spare: the last step's verdict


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
    # issue 14: the watcher role is unfilled (no holder, no spare able to take it): what the
    # lost watcher left (degraded.py). None: a watcher acts, or one may come.
    no_watcher: LastWatch | None = None
    # k > 2 pushers: what this pusher holds of every pusher other than itself and its partner,
    # by slot (config.peer_slots), read as the partner's is.
    peers: Mapping[int, PeerInputs] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class PeerInputs:
    """One more pusher of a team of k > 2, as ``PusherInputs`` has the partner: its newest
    state at or before tick−1 (``latest``, and what that announced), the earlier ones by tick,
    and whether its liveliness was lost."""

    latest: TimedPose | None
    held: HeldPerceptions | None = None
    states: Mapping[int, StateRecord] = field(default_factory=dict)
    gone: bool = False


STALLED_EVENT = "formation_stalled"  # the event kind the run's report keys its stall on
DEGRADED_GO_EVENT = "degraded_go"  # no watcher, no spare: going on with the last map
# No watcher, no spare: a degraded stop held FINAL_STOP_S, on which the simulator ends the run.
STOPPED_FOR_GOOD_EVENT = "stopped_for_good"
# The progress watchdog's stall held FINAL_STOP_S, on which the simulator ends the run too.
STALLED_FOR_GOOD_EVENT = "stalled_for_good"
# No watcher: a perception is never too old to be *chosen* (degraded.py bounds its age itself).
_NEVER_STALE = 1 << 40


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
    confirmed, acting, partner, team = decide(config, inputs, memory)
    formation = acting.formation
    # The re-centring turn's budget against a tracking turn: counted afresh in each mode.
    against_ticks = memory.against_ticks if formation.mode is memory.formation.mode else 0
    against_ok = against_ticks < AGAINST_TURN_BUDGET_S * config.control_hz
    if config.outer:
        wheels = pusher_wheels(
            formation, config.side, own, partner, inputs.box, config.params, config.robot,
            config.box, against_ok,
        )  # fmt: skip
        against_ticks += against_ok and turns_against(
            formation, config.side, inputs.box, config.params, config.robot, config.box
        )
    else:
        wheels = _between_wheels(config, formation, team, inputs.box)
    stalled = _stalled(memory.formation, formation)
    stalled += _degraded_events(memory, acting.verdict)
    degraded = None if acting.verdict is None else acting.verdict.go
    stops, why = _stops_in_a_row(memory, acting.verdict)
    stalled += _for_good(config, stops, why)
    stalled_ticks = memory.stalled_ticks + 1 if stands_stalled(formation) else 0
    stalled += _stalled_for_good(config, stalled_ticks, formation.stall_reason)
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
        degraded_go=degraded,
        degraded_stops=stops,
        degraded_why=why,
        stalled_ticks=stalled_ticks,
    )
    return PusherOutput(memory, wheels, events, acting.perception_tick)


def decide(
    config: PusherConfig, inputs: PusherInputs, memory: PusherMemory
) -> tuple[Decided, Decided, Pose, dict[int, Pose] | None]:
    """The formation decision at ``inputs.tick`` (snapshots.py): the confirmed chain stepped
    over the snapshots now settled, the predicted one on from it to tick−1 (the same when
    nothing is late), the partner's pose in the last snapshot, and every pusher's pose in it
    by slot (None: no snapshot stepped)."""
    confirmed = memory.confirmed or Decided(inputs.tick - 2, memory.formation, memory.agreed_before)
    own = own_records(config, inputs)
    peers = {slot: peer_records(config, inputs, slot) for slot in config.peer_slots()}
    plan = snapshot_plan(
        inputs.tick, confirmed.tick, own, partner_records(config, inputs),
        wait_ticks=_wait_ticks(config),
        stale_ticks=config.params.partner_stale_ticks, partner_gone=inputs.partner_gone,
        peers=tuple(peers.values()),
    )  # fmt: skip
    decided, model, partner = confirmed, None, config.partner_start()
    team: dict[int, Pose] | None = None
    for index, snap in enumerate(plan.confirm + plan.predict):
        partner, model = _partner_pose(config, inputs, snap, decided.formation, model)
        others = {slot: _peer_at(config, inputs, slot, snap, own, peers[slot]) for slot in peers}
        decided = _step(
            config, decided, snap, partner, inputs.perceptions, others, inputs.no_watcher
        )
        team = {config.own_slot: snap.own, config.partner_slot: partner}
        team.update((slot, peer.pose) for slot, peer in others.items())
        if index == len(plan.confirm) - 1:
            confirmed = decided
    return confirmed, decided, partner, team


@dataclass(frozen=True, slots=True)
class _PeerAt:
    """One more pusher (k > 2) in a snapshot, as the partner is in it."""

    pose: Pose
    held: HeldPerceptions | None
    current: bool  # its state of the snapshot's tick is in
    ok: bool  # not gone, and that state (or the newest before) is fresh


def _peer_at(
    config: PusherConfig,
    inputs: PusherInputs,
    slot: int,
    snap: Snapshot,
    own: Mapping[int, StateRecord],
    records: Mapping[int, StateRecord],
) -> _PeerAt:
    """Pusher ``slot`` in the snapshot of ``snap.tick``: its state of that tick; else its
    newest before, carried by this pusher's own motion since (snapshots.predicted_pose: the k
    push one rigid box) while it may just be late, as it last said once silent for longer, its
    announcement standing in (agreement.py); else its start posture, not fresh (the formation
    halts)."""
    peer = inputs.peers.get(slot)
    gone = peer is not None and peer.gone
    record = records.get(snap.tick)
    if record is not None:
        return _PeerAt(record.pose, record.held, True, not gone)
    stale = config.params.partner_stale_ticks
    for then in range(snap.tick - 1, snap.tick - 2 - max(STATE_RECORD_TICKS, stale), -1):
        record = records.get(then)
        if record is None:
            continue
        mine = own.get(then)
        # Silent for longer than a late state may be: as it last said, as the partner is
        # (_partner_pose): its robot stops at its drivers' timeout, it does not drive on.
        silent = snap.tick - then > _wait_ticks(config)
        pose = (
            record.pose
            if mine is None or silent
            else predicted_pose(record.pose, mine.pose, snap.own)
        )
        # No feedback holds a pusher between the outer two (the outer pair's law holds only
        # their own shape): silent that long, it halts the formation instead of being left
        # behind while the others push on until it is stale.
        between = 1 < slot < config.pushers
        fresh = snap.tick - then <= stale and not (between and silent)
        return _PeerAt(pose, record.held, False, not gone and fresh)
    return _PeerAt(config.start_of(slot), None, False, False)


def _between_wheels(
    config: PusherConfig,
    formation: FormationState,
    team: Mapping[int, Pose] | None,
    box: BoxSensing,
) -> WheelSpeeds:
    """A pusher between the outer two (k_pushers.py): its station against the outer pair's
    line in the last snapshot (its own pose of that tick: the outer pair's of the same)."""
    slot, k = config.own_slot, config.pushers
    error = None
    if team is not None:
        offset = station_offset_m(slot, k, formation.spacing_m)
        error = station_error(team[slot], team[1], team[k], offset)
    return inner_pusher_wheels(formation, slot, k, error, box, config.params, config.robot)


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
    if not config.outer:
        # A pusher between predicts the outer one it is keyed on rigidly: the pair's model
        # (model_pair) is the outer pair's law.
        return predicted_pose(snap.partner.pose, snap.own_then, snap.own), None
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
    peers: Mapping[int, _PeerAt],
    no_watcher: LastWatch | None = None,
) -> Decided:
    """One formation step on the snapshot of ``snap.tick``, deciding tick ``snap.tick + 1``;
    with k > 2 pushers every one of them in it (``peers``: those beside the partner)."""
    tick = snap.tick + 1
    held = None if snap.partner is None else snap.partner.held
    stale = config.params.perception_stale_ticks if no_watcher is None else _NEVER_STALE
    choice = perception_tick_to_use(
        tick, snap.own_held, held, snap.partner_current, stale, decided.agreed_before,
        peers=tuple((peer.held, peer.current) for peer in peers.values()),
    )  # fmt: skip
    if not config.agreed_perception:  # the test-only weakened team
        newest = snap.own_held.newest_tick
        choice = PerceptionChoice(newest if newest >= 0 else None, False)
    if no_watcher is not None and choice.tick is None:
        choice = PerceptionChoice(_newest_held(perceptions, snap.tick), False)
    perception = usable_perception(config.params, tick, choice.tick, perceptions, stale)
    poses = {config.own_slot: snap.own, config.partner_slot: partner}
    poses.update((slot, peer.pose) for slot, peer in peers.items())
    k = config.pushers
    verdict = None
    if no_watcher is not None:  # the outer pair's poses: the formation's width
        age = 0 if choice.tick is None else tick - 1 - choice.tick
        verdict = degraded_verdict(
            perception, poses[1], poses[k], no_watcher.pose, no_watcher.lidar_range_m,
            config.box, config.robot, config.params, config.control_hz, age_ticks=age,
        )  # fmt: skip
        perception = perception if verdict.go else None  # halts, keeping its avoidance
    formation = formation_step(
        decided.formation, poses[1], poses[k], perception, config.params, config.robot,
        config.box, partner_ok=snap.partner_ok and all(peer.ok for peer in peers.values()),
        control_dt_s=1.0 / config.control_hz, map_allowance_m=config.map_allowance_m,
        heading_sigma_rad=config.heading_sigma_rad,
        between=tuple(poses[slot] for slot in range(2, k)),
    )  # fmt: skip
    if verdict is not None and verdict.go:
        verdict = _unscannable(verdict, formation)
    agreed = decided.agreed_before or choice.agreed
    return Decided(snap.tick, formation, agreed, choice.tick, verdict)


def _unscannable(verdict: DegradedVerdict, formation: FormationState) -> DegradedVerdict:
    """No watcher, no spare: a formation holding for ground nobody scanned (WAIT_SCAN) waits
    for a scout that cannot come; that is a stop, and the verdict says where (else the hold
    ran until the last map was too old, and the reason said only that)."""
    spot = formation.unscanned
    if formation.mode is not Mode.WAIT_SCAN or spot is None:
        return verdict
    return DegradedVerdict(
        False,
        f"{DEGRADED_PREFIX}: the way at ({spot.x_m:.1f}, {spot.y_m:.1f}) m was never scanned,"
        " and no watcher is left to scan it (not mapped)",
    )


def own_records(config: PusherConfig, inputs: PusherInputs) -> Mapping[int, StateRecord]:
    """Its own states by tick: the earlier ones, that of tick−1 (its start posture when it
    has no pose of its own yet), and at a run's start the start posture as of tick −1."""
    own = inputs.own_previous if inputs.own_previous is not None else config.own_start()
    newest: dict[int, StateRecord] = {}
    if _from_the_start(inputs):
        newest[-1] = StateRecord(config.own_start(), NOTHING_HELD)
    newest[inputs.tick - 1] = StateRecord(own, inputs.own_held)  # tick 0: over the start's
    return RecordsWith(inputs.own_states, newest)


def partner_records(config: PusherConfig, inputs: PusherInputs) -> Mapping[int, StateRecord]:
    """The partner's states by tick: the earlier ones held and its newest; at a run's start,
    before any has come, its start posture as of tick −1 (the paper's constraint 3: the start
    postures are known), so that both start at the same tick whatever the delays."""
    newest: dict[int, StateRecord] = {}
    if inputs.partner is not None:
        held = inputs.partner_held if inputs.partner_held is not None else NOTHING_HELD
        newest[inputs.partner.tick] = StateRecord(inputs.partner.pose, held)
    elif _from_the_start(inputs):
        newest[-1] = StateRecord(config.partner_start(), NOTHING_HELD)
    return RecordsWith(inputs.partner_states, newest)


class RecordsWith(Mapping[int, StateRecord]):
    """``earlier`` with ``newest`` laid over it, without copying ``earlier``.

    The snapshots read a few ticks by ``get``; a shell's buffers hold a few seconds of states,
    and copying them into a dict every tick cost a pusher more than its whole formation step
    (cProfile, composed paper_static: 0.25 s of a 2.2 s run, 60 look-ups per tick).
    """

    __slots__ = ("_earlier", "_newest")

    def __init__(self, earlier: Mapping[int, StateRecord], newest: dict[int, StateRecord]) -> None:
        self._earlier = earlier
        self._newest = newest

    def __getitem__(self, tick: int) -> StateRecord:
        found = self._newest.get(tick)
        return self._earlier[tick] if found is None else found

    def __iter__(self) -> Iterator[int]:
        return iter(sorted(set(self._earlier) | set(self._newest)))

    def __len__(self) -> int:
        return len(set(self._earlier) | set(self._newest))


def peer_records(
    config: PusherConfig, inputs: PusherInputs, slot: int
) -> Mapping[int, StateRecord]:
    """Pusher ``slot``'s states by tick (k > 2), as partner_records reads the partner's."""
    peer = inputs.peers.get(slot)
    newest: dict[int, StateRecord] = {}
    if peer is not None and peer.latest is not None:
        held = peer.held if peer.held is not None else NOTHING_HELD
        newest[peer.latest.tick] = StateRecord(peer.latest.pose, held)
    elif _from_the_start(inputs):
        newest[-1] = StateRecord(config.start_of(slot), NOTHING_HELD)
    return RecordsWith({} if peer is None else peer.states, newest)


def _from_the_start(inputs: PusherInputs) -> bool:
    """Both pushers are where the run started them: this one joined at tick 0, the partner
    has not restarted."""
    return inputs.joined_tick == 0 and inputs.partner_returns == 0


def _stalled(before: FormationState, after: FormationState) -> tuple[PusherEvent, ...]:
    """An event when the progress watchdog stops the formation for good (it says why)."""
    if after.mode is Mode.STALLED and before.mode is not Mode.STALLED:
        return (PusherEvent(STALLED_EVENT, after.stall_reason),)
    return ()


def stands_stalled(formation: FormationState) -> bool:
    """The progress watchdog has stopped the formation: STALLED, or a fail-safe STOP that
    resumes into STALLED (modes.py: a stall is never undone by the formation itself)."""
    return formation.mode is Mode.STALLED or (
        formation.mode is Mode.STOP and formation.previous is Mode.STALLED
    )


def _stalled_for_good(
    config: PusherConfig, stalled_ticks: int, why: str
) -> tuple[PusherEvent, ...]:
    """Once, at the decision that makes the watchdog's stall FINAL_STOP_S old: by then the
    formation stands (as for a degraded stop, degraded.py), and nothing the pushers decide
    can move it again — STALLED ignores every perception, so unlike a degraded stop no
    watcher coming back undoes it. Only what the pushers do not decide could (a pusher
    restarted or replaced, which starts from the initial formation state). The simulator ends
    the run on it, with the stall's reason (sim_stops.py)."""
    if stalled_ticks != final_stop_ticks(config.control_hz):
        return ()
    return (PusherEvent(STALLED_FOR_GOOD_EVENT, why),)


def _newest_held(perceptions: Mapping[int, PerceptionView], tick: int) -> int | None:
    """No watcher: the newest perception held up to ``tick``, when no announcement names one
    both hold (the first degraded tick: the states of tick−1 announced only the last
    HELD_WINDOW_TICKS ticks, and the watcher has been silent longer)."""
    return max((t for t in perceptions if t <= tick), default=None)


def _degraded_events(
    memory: PusherMemory, verdict: DegradedVerdict | None
) -> tuple[PusherEvent, ...]:
    """No watcher, no spare: an event each time the verdict turns (not each tick: its reason
    carries distances that change as the box moves)."""
    if verdict is None or verdict.go == memory.degraded_go:
        return ()
    return (degraded_event(verdict),)


def _stops_in_a_row(memory: PusherMemory, verdict: DegradedVerdict | None) -> tuple[int, str]:
    """Degraded stops in a row up to this decision, and the reason of the first: what its
    ``formation_stalled`` said (the run's ``stall``), not the distances of later ticks."""
    if verdict is None or verdict.go:
        return 0, ""
    if memory.degraded_stops == 0:
        return 1, verdict.reason
    return memory.degraded_stops + 1, memory.degraded_why


def _for_good(config: PusherConfig, stops: int, why: str) -> tuple[PusherEvent, ...]:
    """Once, at the decision that makes ``stops`` degraded stops in a row ``FINAL_STOP_S``
    long: the stop is for good (degraded.py), announced with the reason it stopped for."""
    if stops != final_stop_ticks(config.control_hz):
        return ()
    return (PusherEvent(STOPPED_FOR_GOOD_EVENT, why),)


def degraded_event(verdict: DegradedVerdict) -> PusherEvent:
    """The event a degraded verdict is reported by: a stop is ``formation_stalled`` (the run's
    ``stall`` says why), going on ``degraded_go``."""
    return PusherEvent(DEGRADED_GO_EVENT if verdict.go else STALLED_EVENT, verdict.reason)


def usable_perception(
    params: StrategyParams,
    tick: int,
    perception_tick: int | None,
    perceptions: Mapping[int, PerceptionView],
    stale_ticks: int | None = None,
) -> PerceptionView | None:
    """The perception of ``perception_tick`` if it is held, fresh enough at ``tick`` (counted
    from tick−1, the snapshot's; ``stale_ticks``, by default the parameters') and has a
    destination, else None (halt)."""
    limit = params.perception_stale_ticks if stale_ticks is None else stale_ticks
    if perception_tick is None or is_stale(tick - 1, perception_tick, limit):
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
    else:
        memory = _stood(memory, inputs.tick)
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
        memory,
        formation=config.initial_formation(),
        agreed_before=False,
        confirmed=None,
        held="",
        docking=False,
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


def _after_blind(memory: PusherMemory, tick: int) -> PusherMemory:
    """Ticks with no decision between its last one (``acted_pose``) and this one were blind:
    it stood (wheels 0) through tick−1."""
    acted = memory.acted_pose
    if acted is not None and acted.tick < tick - 1:
        return _stood(memory, tick - 1)
    return memory


def _driven_since(memory: PusherMemory, inputs: PusherInputs) -> int:
    """The tick the off-contact clock runs from: its last contact (none yet: the tick it
    joined), or the last tick it stood since (held, stopped, blind: ``stood_tick``)."""
    since = memory.contact_tick if memory.contact_tick is not None else inputs.joined_tick
    if memory.stood_tick is not None:
        since = max(since, memory.stood_tick)
    return since


def _stood(memory: PusherMemory, tick: int) -> PusherMemory:
    """It stands this tick of its own accord (not by the box-lost stop): the off-contact clock
    starts afresh when it drives again."""
    if memory.stood_tick == tick:
        return memory
    return replace(memory, stood_tick=tick)


def _contact_watch(
    config: PusherConfig, inputs: PusherInputs, memory: PusherMemory, wheels: WheelSpeeds
) -> tuple[PusherMemory, WheelSpeeds, tuple[PusherEvent, ...]]:
    """Docking again when a driving pusher is off contact for long, stopping when for too long
    (see the module docstring); the wheels it drives and an event when docking starts/ends."""
    params, view, tick = config.params, inputs.box, inputs.tick
    assert view is not None
    memory = _after_blind(memory, tick)
    resquare_ticks = memory.resquare_ticks + 1 if _resquaring(config, memory, view) else 0
    memory = replace(memory, resquare_ticks=resquare_ticks)
    if 0 < resquare_ticks <= RESQUARE_BUDGET_S * config.control_hz:  # following the spun face
        return replace(memory, contact_tick=tick, docking=False), wheels, ()
    if at_contact(view, params, config.robot):
        events = (PusherEvent("box_docked", "at the box again"),) if memory.docking else ()
        return replace(memory, contact_tick=tick, docking=False), wheels, events
    since = _driven_since(memory, inputs)
    away = tick - since
    if wheels == STOPPED:
        return _stood(memory, tick), wheels, ()
    if away <= params.box_lost_ticks:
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
