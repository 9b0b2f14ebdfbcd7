"""Which snapshots a pusher's formation steps over at a tick, also when partner states are late.

A *snapshot of tick j* is what both pushers' AgentStates of j carried: the two poses and the
perceptions each announced holding (agreement.py picks the one to decide from). The formation
steps once per snapshot tick. When the partner's state of k−1 is late at tick k (delayed, or
lost), deciding from its newest older state beside the own pose of k−1 mixes two ticks, and
each pusher mixes them the other way round: they step their formations on different pairs, the
pair's shape looks wrong by v·delay, and as the formation state carries on (filtered shape,
avoidance, watchdog) their decisions part for good (the hunt's world 396 with the states 3 ± 1
ticks late: modes apart for 32 ticks, one pusher stalled while the other drove). So each pusher
steps two chains over the same function (pusher_tick.py):

* the **confirmed** chain steps *every* snapshot tick in order, up to the newest tick before
  which every partner state has come: both states of the same tick, the same perception
  (agreement.py), in the same order at both pushers, so both confirmed formation states are
  the same, however late the states came;
* the **predicted** chain, which drives the wheels at tick k, steps on from the confirmed one
  over the ticks up to k−1 whose partner state is still out, with the own state of each and the
  partner's pose *predicted*: its pose relative to this pusher in its newest state before, moved
  by this pusher's own motion since (:func:`predicted_pose`). The two push one box as one
  rigid body, so the relative pose changes only as fast as the pair's shape does — millimetres
  in a few ticks — while the world pose moves 4 cm a tick. It is stepped again from the
  confirmed state at every tick and never carried on, so a prediction's error lasts only until
  the real state comes; both pushers predict the same rigid motion, so they act at the same
  tick, whatever each one's delay.

Nothing late: the last snapshot is complete, nothing is predicted, and the chain is the one step
per tick it always was (no delay added). A partner state still missing ``wait_ticks`` after its
tick is taken as lost: its prediction is confirmed in its place (the partner may have had this
pusher's state of that tick: the two confirmed formations then differ by that one step's
prediction error, which the shape filter forgets at 15 % a tick; the modes part only if that
step sat on a threshold). The steps per tick are bounded: at most ``wait_ticks`` predicted,
and no snapshot older than :data:`STATE_RECORD_TICKS` is stepped.

Snapshots of ticks this pusher published no state of (before it joined, or while frozen) are
not stepped: there is nothing of its own to decide from, and the partner has nothing of it
either.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final

from agents.strategy.agreement import HeldPerceptions
from agents.strategy.dead_reckoning import dead_reckoned
from agents.strategy.formation import FormationState
from agents.strategy.geometry import Point, Pose, to_local, to_world
from agents.strategy.pusher import pusher_wheels
from agents.strategy.wheels import PusherSide
from bus_schemas.geometry import wrap_angle
from bus_schemas.messages import BoxSensing
from bus_schemas.scenario import BoxSpec, RobotParams, StrategyParams

# How many ticks of states (own and partner's) a pusher keeps for its snapshots: longer than
# the default partner_stale_ticks (20), so a prediction finds the own state of its reference.
STATE_RECORD_TICKS: Final = 32


@dataclass(frozen=True, slots=True)
class StateRecord:
    """What one pusher's AgentState of a tick carried, as the formation decision reads it."""

    pose: Pose
    held: HeldPerceptions


@dataclass(frozen=True, slots=True)
class Snapshot:
    """Both pushers' inputs of one tick, as one formation step takes them; the partner's pose
    is this tick's (``partner_tick == tick``) or to be predicted from an older one."""

    tick: int
    own: Pose
    own_held: HeldPerceptions
    partner: StateRecord | None  # its state of partner_tick (None: nothing heard of it)
    partner_tick: int  # the tick of that state
    partner_ok: bool  # not gone, and that state is fresh
    own_then: Pose | None = None  # the own pose of partner_tick, when older (None: not known)

    @property
    def partner_current(self) -> bool:
        return self.partner is not None and self.partner_tick == self.tick


@dataclass(frozen=True, slots=True)
class SnapshotPlan:
    confirm: tuple[Snapshot, ...]  # complete (or given up as lost), to step in order
    predict: tuple[Snapshot, ...]  # after them, with the partner's pose predicted


def predicted_pose(partner_then: Pose, own_then: Pose, own_now: Pose) -> Pose:
    """The partner's pose now, from its pose at an earlier tick and this pusher's poses then
    and now: the relative pose of then, carried by the own motion since (a rigid pair)."""
    rel = to_local(own_then, Point(x_m=partner_then.x_m, y_m=partner_then.y_m))
    moved = to_world(own_now, rel)
    heading = wrap_angle(own_now.theta_rad + partner_then.theta_rad - own_then.theta_rad)
    return Pose(x_m=moved.x_m, y_m=moved.y_m, theta_rad=heading)


def snapshot_plan(
    tick: int,
    confirmed_tick: int,
    own: Mapping[int, StateRecord],
    partner: Mapping[int, StateRecord],
    *,
    wait_ticks: int,
    stale_ticks: int,
    partner_gone: bool,
    peers: Sequence[Mapping[int, StateRecord]] = (),
) -> SnapshotPlan:
    """The snapshots to step at ``tick`` after the confirmed chain's ``confirmed_tick``: the
    ticks up to tick−1 that ``own`` (its states, by tick) has, with ``partner`` (the partner's
    states held, by tick) — see the module docstring. Only records of ticks before ``tick``
    are read (later ones may have arrived or not, depending on timing). With k > 2 pushers
    ``peers`` are the states of the others, by tick: a snapshot is complete (confirmed) once
    every one of the k states of its tick is in, or given up as lost as the partner's is."""
    confirm: list[Snapshot] = []
    predict: list[Snapshot] = []
    for j in range(max(confirmed_tick + 1, tick - 1 - STATE_RECORD_TICKS), tick):
        mine = own.get(j)
        if mine is None:
            continue  # no state of its own of that tick: nothing to step (see the docstring)
        theirs = partner.get(j)
        if theirs is not None:
            snap = Snapshot(j, mine.pose, mine.held, theirs, j, not partner_gone)
        else:
            snap = _without_partner(j, mine, own, partner, stale_ticks, partner_gone)
        complete = theirs is not None and all(j in states for states in peers)
        settled = complete or j <= tick - 1 - wait_ticks
        (confirm if settled and not predict else predict).append(snap)
    return SnapshotPlan(tuple(confirm), tuple(predict))


def _without_partner(
    j: int,
    mine: StateRecord,
    own: Mapping[int, StateRecord],
    partner: Mapping[int, StateRecord],
    stale_ticks: int,
    partner_gone: bool,
) -> Snapshot:
    """The snapshot of tick j without the partner's state of j: its newest state before j
    (the prediction's start; its announcement stands in, agreement.py), fresh while it is."""
    for then in range(j - 1, j - 2 - max(STATE_RECORD_TICKS, stale_ticks), -1):
        theirs = partner.get(then)
        if theirs is None:
            continue
        mine_then = own.get(then)
        fresh = not partner_gone and j - then <= stale_ticks
        return Snapshot(j, mine.pose, mine.held, theirs, then, fresh,
                        None if mine_then is None else mine_then.pose)  # fmt: skip
    return Snapshot(j, mine.pose, mine.held, None, -1, False)


@dataclass(frozen=True, slots=True)
class PairModel:
    """Both pushers' poses as their wheel law moves them on from the tick of the partner's
    newest state: what the prediction knows of the pair's shape since (see model_pair)."""

    since: int  # the tick of the partner's state it started from
    tick: int
    own: Pose
    partner: Pose


def model_pair(
    model: PairModel,
    to_tick: int,
    formation: FormationState,
    side: PusherSide,
    box_view: BoxSensing | None,
    params: StrategyParams,
    robot: RobotParams,
    box: BoxSpec,
    dt_s: float,
) -> PairModel:
    """``model`` carried on to ``to_tick`` by the wheels each pusher's law gives in
    ``formation`` (the mode's law and the formation feedback, pusher.py), tick by tick.

    Carrying the old relative pose rigidly would freeze the pair's shape at the partner's last
    state, and the formation feedback (which turns each pusher towards the other's heading)
    would then act on a shape that many ticks old: a delayed loop, which oscillates — the heading
    difference grew ±4 → ±28 mrad in 10 s with states 3 ± 1 ticks late, 20 mm of deviation. The
    law is the partner's too (it mirrors this pusher's correction), so its part of the shape's
    change is predicted, and this pusher's own part is measured (the prediction is placed on its
    own pose: :func:`placed`): the remedy for a delayed loop a Smith predictor is.
    """
    own, partner = model.own, model.partner
    other: PusherSide = "right" if side == "left" else "left"
    for _ in range(model.tick, to_tick):
        own_wheels = pusher_wheels(formation, side, own, partner, box_view, params, robot, box)
        partner_wheels = pusher_wheels(formation, other, partner, own, box_view, params, robot, box)
        own = dead_reckoned(own, own_wheels, robot, dt_s)
        partner = dead_reckoned(partner, partner_wheels, robot, dt_s)
    return PairModel(model.since, max(model.tick, to_tick), own, partner)


def placed(model: PairModel, own_now: Pose) -> Pose:
    """The partner's pose predicted by ``model``, relative to this pusher's measured pose."""
    return predicted_pose(model.partner, model.own, own_now)


__all__ = [
    "STATE_RECORD_TICKS",
    "PairModel",
    "Snapshot",
    "SnapshotPlan",
    "StateRecord",
    "model_pair",
    "placed",
    "predicted_pose",
    "snapshot_plan",
]
