"""A single-process closed loop: the pymunk world and the pure strategy, no bus.

It calls the same tick functions as the process shells (``watcher_tick``, ``pusher_tick``) with
the inputs a lockstep run over the bus delivers, so the baseline every speed figure is compared
with is the product's strategy (tests/integration/test_harness_equals_bus.py checks that the
trajectories are identical): the watcher acts on its own pose and sensors of tick k; each pusher
on its own pose and box sensing of tick k, both pushers' poses of tick k−1 (the partner's comes
in its state message of k−1) and the watcher's perception of tick k−1. The world's readings are
the contract's messages, stamped here as the simulator's Outbox would. Nobody reads ground
truth except the metrics.

Perception loss is modelled as the bus runtime decides it: at each pusher independently, from a
fault plan, the seed and the perception message's own header (``faults=``: the very engine the
bus uses), and each pusher announces in its state what it holds; the two decide from the newest
perception both announced (agents/strategy/agreement.py). The partner states (``agent/*/state``)
may be dropped or delayed by ticks too, as the lockstep runtime holds them (a state of tick t
held until tick r reaches its receiver's decision of r + 1, pushwatch/faults/inbox.py), and
each pusher then steps the snapshots it holds (agents/strategy/snapshots.py). ``faults`` may do
only that: duplicates, reordering and the rest need the bus.

Run it as a script to print a table: ``.venv/bin/python -m tests.harness.closed_loop [names]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import msgspec

from agents.strategy import (
    HELD_WINDOW_TICKS,
    NOTHING_HELD,
    STATE_RECORD_TICKS,
    FormationState,
    PerceptionView,
    PusherConfig,
    PusherInputs,
    PusherMemory,
    PusherSide,
    StateRecord,
    TimedPose,
    WatcherConfig,
    WatcherReadings,
    held_perceptions,
    initial_pusher_memory,
    initial_watcher_memory,
    map_allowance_m,
    pusher_tick,
    watcher_tick,
)
from agents.strategy.pusher_tick import PeerInputs
from agents.strategy.scouting import FormationSeen
from agents.strategy.wheels import satisfies_eq5
from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from bus_schemas.keys import PUSHER_LEFT, PUSHER_RIGHT, PUSHERS, SIMULATOR, WATCHER
from bus_schemas.scenario import NoiseSpec, Scenario, StrategyParams, load, one_team_names
from bus_schemas.team import find, formation_team, robot_ids
from pushwatch.faults.engine import Action, FaultEngine
from pushwatch.faults.plan import NOT_AGENTS, FaultPlan
from pushwatch.faults.plan import load as load_plan
from sim.metrics import ClearanceTracker, DeviationTracker
from sim.world import World

# The pair's sides by process name (the takeover loop's two pushers).
SIDES: tuple[tuple[str, PusherSide], ...] = ((PUSHER_LEFT, "left"), (PUSHER_RIGHT, "right"))

MODERATE_NOISE = NoiseSpec(
    range_sigma_m=0.02, bearing_sigma_rad=0.008727, pose_sigma_m=0.01, pose_sigma_rad=0.005236
)


@dataclass
class RunResult:
    scenario: str
    seed: int
    success: bool
    sim_time_s: float
    ticks: int
    final_distance_m: float
    mean_deviation_m: float
    max_deviation_m: float
    obstacle_collisions: int
    wheel_limit_violations: int
    strategy_eq5_violations: int  # wheel speeds the strategy returned outside [0, φ̇_MAX]
    min_box_clearance_m: float
    min_robot_clearance_m: float
    mode_switches: int
    wall_time_s: float
    # Ticks at which the two pushers decided from different perceptions (agreement.py: only
    # when no perception both hold is fresh); from the first, their formations may differ.
    perception_apart_ticks: int = 0
    modes: Counter[str] = field(default_factory=Counter)
    trace: list[tuple[int, str, str]] = field(default_factory=list)  # (tick, formation, watcher)

    def row(self) -> str:
        return (
            f"{self.scenario:<16} {self.seed:>4} {'yes' if self.success else 'NO':>4} "
            f"{self.sim_time_s:7.1f} {self.final_distance_m:6.2f} "
            f"{self.mean_deviation_m:8.4f} {self.max_deviation_m:8.4f} "
            f"{self.obstacle_collisions:4d} {self.wheel_limit_violations:4d} "
            f"{self.min_box_clearance_m:6.2f} {self.min_robot_clearance_m:6.2f} "
            f"{self.mode_switches:5d} {self.wall_time_s:6.1f}"
        )


HEADER = (
    f"{'scenario':<16} {'seed':>4} {'ok':>4} {'time_s':>7} {'dist':>6} "
    f"{'dev_mean':>8} {'dev_max':>8} {'coll':>4} {'viol':>4} {'boxclr':>6} {'botclr':>6} "
    f"{'modes':>5} {'wall_s':>6}"
)


class Readings:
    """One tick's readings, in the order the simulator reads them (the noise streams then draw
    the same numbers), each stamped as the simulator's Outbox would stamp it."""

    def __init__(self) -> None:
        self._seq: dict[str, Sequencer] = {}

    def _header(self, key: str, tick: int, stamp_ns: int) -> m.Header:
        seq = self._seq.get(key)
        if seq is None:
            seq = self._seq[key] = Sequencer(SIMULATOR)
        return seq.header(tick, stamp_ns)

    def read(
        self, world: World, pushers: tuple[str, ...] = PUSHERS
    ) -> tuple[dict[str, m.RobotPose], m.LidarScan, m.TargetSighting, dict[str, m.BoxSensing]]:
        tick, stamp = world.tick, world.sim_time_ns
        robots = (WATCHER, *pushers)
        poses = {r: world.robot_pose(r, self._header(f"{r}/pose", tick, stamp)) for r in robots}
        scan = world.lidar(WATCHER, self._header("lidar", tick, stamp))
        seen = world.target(WATCHER, self._header("target", tick, stamp))
        boxes = {p: world.box_sensing(p, self._header(f"{p}/box", tick, stamp)) for p in pushers}
        return poses, scan, seen, boxes


PERCEPTION_KEY = "agent/watcher/perception"


class LinkFaults:
    """Which pusher loses or gets late which perception and partner state, as the bus runtime's
    fault layer decides it: the plan's engine at each receiver, on the message's header (the
    watcher publishes one perception a tick and each pusher one state, so the seq is the tick).
    """

    def __init__(
        self,
        plan: FaultPlan | str,
        seed: int,
        pushers: tuple[str, ...] = PUSHERS,
        team: tuple[str, ...] | None = None,
    ) -> None:
        plan = load_plan(plan) if isinstance(plan, str) else plan
        # The run's processes, as the bus runtime gives its engine (bus/process.py); the
        # watcher receives the pushers' states too (scouting.py).
        processes = (*NOT_AGENTS, *(team if team is not None else (WATCHER, *pushers)))
        self._engines = {
            name: FaultEngine(plan, seed, name, processes=processes) for name in (*pushers, WATCHER)
        }

    def dropped(self, receiver: str, tick: int, stamp_ns: int) -> bool:
        """Whether ``receiver`` loses the perception of ``tick``."""
        return self.state_due(receiver, WATCHER, tick, stamp_ns, PERCEPTION_KEY) is None

    def state_due(
        self,
        receiver: str,
        sender: str,
        tick: int,
        stamp_ns: int,
        key: str | None = None,
        lag: int = 1,
    ) -> int | None:
        """The decision tick of ``receiver`` at which the message of ``tick`` (by default the
        partner state of ``sender``) is there; None: dropped. ``lag``: the consume lag of a
        held message (a pusher's, 1: it decides tick k from what its peers said at k-1; the
        watcher's 0, faults/inbox.py)."""
        key = key or f"agent/{sender}/state"
        decision = self._engines[receiver].on_message(key, sender, tick, tick, stamp_ns / 1e9)
        plain = decision.copies == 1 and not decision.reorder
        if decision.action is Action.DROP and plain:
            return None
        if decision.action is Action.DELIVER and plain:
            return tick + 1
        if decision.action is Action.HOLD and plain and decision.release_tick is not None:
            if key == PERCEPTION_KEY:
                raise ValueError("the harness does not delay perceptions")
            return max(decision.release_tick + lag, tick + 1)  # consume lag (faults/inbox)
        raise ValueError("the harness models drops and tick delays only, not " + str(decision))


def run(
    scenario: Scenario | str,
    seed: int = 0,
    *,
    strategy: StrategyParams | None = None,
    noise: NoiseSpec | None = None,
    max_time_s: float | None = None,
    keep_trace: bool = False,
    faults: FaultPlan | str | None = None,
    on_tick: Callable[[World], None] | None = None,
    pushes: FaultPlan | str | None = None,
) -> RunResult:
    """One run. ``faults``: a fault plan (or its name) whose perception drops and partner state
    drops and delays apply, per pusher, as over the bus. ``on_tick(world)`` sees the world once per tick, before its readings (e.g.
    to record the trajectory). ``pushes``: a fault plan (or its name) whose push rules the world
    applies, as the simulator hands them to its world (e.g. ``box_shoved``)."""
    sc = load(scenario) if isinstance(scenario, str) else scenario
    if strategy is not None:
        sc = msgspec.structs.replace(sc, strategy=strategy)
    if noise is not None:
        sc = msgspec.structs.replace(sc, noise=noise)
    if max_time_s is not None:
        sc = msgspec.structs.replace(sc, sim=msgspec.structs.replace(sc.sim, max_time_s=max_time_s))
    params, robot, box = sc.strategy, sc.robot, sc.box
    extra = (
        () if pushes is None else (load_plan(pushes) if isinstance(pushes, str) else pushes).pushes
    )
    world = World(sc, seed, extra_pushes=extra)
    dt_s = 1.0 / sc.sim.control_hz
    max_ticks = int(sc.sim.max_time_s * sc.sim.control_hz)

    deviation = DeviationTracker()
    clearance = ClearanceTracker(
        world.obstacle_polygons(), box.width_m, box.depth_m, robot.radius_m
    )
    watcher_config = WatcherConfig(params=params, robot=robot, sensors=sc.sensors, box=box)
    memory = initial_watcher_memory(params)
    # The pushers by slot, pusher_1 … pusher_k from the left (k = 2: pusher_l, pusher_r).
    slots = formation_team(sc.team)
    k = len(slots)
    starts = [_start(sc, name) for name in slots]
    configs = {
        name: PusherConfig(
            side="right" if slot == k else "left",  # a pusher between: unused (its slot)
            start_left=starts[0],
            start_right=starts[-1],
            params=params,
            robot=robot,
            box=box,
            control_hz=sc.sim.control_hz,
            map_allowance_m=map_allowance_m(sc.noise, sc.sensors, params.map_resolution_m),
            heading_sigma_rad=sc.noise.pose_sigma_rad,
            between_starts=tuple(starts[1:-1]),
            slot=0 if slot in (1, k) else slot,
        )
        for slot, name in enumerate(slots, start=1)
    }
    slot_of = {name: slot for slot, name in enumerate(slots, start=1)}
    pushers: dict[str, PusherMemory] = {n: initial_pusher_memory(c) for n, c in configs.items()}
    readings = Readings()
    drops = None if faults is None else LinkFaults(faults, seed, slots, robot_ids(sc.team))
    prev_perception: PerceptionView | None = None
    # Each pusher's perceptions by tick.
    views: dict[str, dict[int, PerceptionView]] = {name: {} for name in slots}
    # Each pusher's own states by tick, and the states it received of every other pusher, by
    # sender: (due tick, record).
    own_states: dict[str, dict[int, StateRecord]] = {name: {} for name in slots}
    sent: dict[str, dict[str, dict[int, tuple[int, StateRecord]]]] = {
        name: {other: {} for other in slots if other != name} for name in slots
    }
    modes: Counter[str] = Counter()
    # Each pusher's states as the watcher receives them: tick -> (due tick, (pose, mode, request)).
    to_watcher: dict[str, dict[int, tuple[int, tuple[m.Pose2, str, m.Point | None]]]] = {
        name: {} for name in slots
    }
    trace: list[tuple[int, str, str]] = []
    switches = 0
    eq5_bad = 0
    last_mode = ""
    apart = 0
    # Each pusher's confirmed formation by snapshot tick (agents/strategy/snapshots.py): the same
    # for both, unless one had to confirm a snapshot without the partner's state (lost).
    confirmed: dict[str, dict[int, FormationState]] = {name: {} for name in slots}
    gave_up = False
    success = False
    wall0 = time.perf_counter()
    while True:
        tick = world.tick
        if on_tick is not None:
            on_tick(world)
        poses, scan, seen, boxes = readings.read(world, slots)
        truth = world.truth()
        robots = {r.name: r.pose for r in truth.robots}
        deviation.update(
            (truth.box.x_m, truth.box.y_m),
            (robots[slots[0]].x_m, robots[slots[0]].y_m),
            (robots[slots[-1]].x_m, robots[slots[-1]].y_m),
            *((robots[name].x_m, robots[name].y_m) for name in slots[1:-1]),
        )
        clearance.update(
            truth.box.x_m,
            truth.box.y_m,
            truth.box.theta_rad,
            {name: (p.x_m, p.y_m) for name, p in robots.items()},
        )
        if world.goal_reached():
            success = True
            break
        if tick >= max_ticks:
            break

        # --- watcher: own pose and sensors of this tick
        seen_now = WatcherReadings(poses[WATCHER].pose, scan, seen, dt_s)
        # The formation as the pushers' states said it (scouting.py): the newest state of
        # each that has reached the watcher by this tick (a fault may drop or hold it, as on
        # the bus); a state leaves before its tick's decision, so it says the mode (and the
        # request) decided the tick before. The left pusher's mode, the first request.
        # A pair only, as the watcher node (nodes/watcher.py _formation): k > 2 pushers are not
        # escorted.
        watcher_heard = {
            name: max((t for t, (due, _) in to_watcher[name].items() if due <= tick and t < tick),
                      default=None)
            for name in slots
        }  # fmt: skip
        pushers_then = None
        left_t, right_t = watcher_heard[slots[0]], watcher_heard[slots[-1]]
        if len(slots) == 2 and left_t is not None and right_t is not None:
            left_said = to_watcher[slots[0]][left_t][1]
            right_said = to_watcher[slots[-1]][right_t][1]
            pushers_then = FormationSeen(
                left_said[0], right_said[0], left_said[1], left_said[2] or right_said[2]
            )
        watched = watcher_tick(watcher_config, tick, seen_now, (), memory, pushers_then)
        memory = watched.memory
        world.set_wheels(WATCHER, *watched.wheels)
        eq5_bad += not satisfies_eq5(watched.wheels, robot.phi_max_radps)

        # --- pushers: the perception of the last tick reaches each (or not); each state of this
        # tick announces what it holds up to the last tick; each decides from its own readings
        # of this tick and both states of the last one (poses, the perception both hold).
        if prev_perception is not None:
            stamp_ns = (tick - 1) * (1_000_000_000 // sc.sim.control_hz)
            for name in slots:
                if drops is None or not drops.dropped(name, tick - 1, stamp_ns):
                    views[name][tick - 1] = prev_perception
                views[name].pop(tick - 1 - 2 * HELD_WINDOW_TICKS, None)
        held_now = {
            name: held_perceptions(t for t in views[name] if t >= tick - 1 - HELD_WINDOW_TICKS)
            for name in slots
        }
        stamp_ns = tick * (1_000_000_000 // sc.sim.control_hz)
        for name in slots:  # each pusher's state of this tick, to every other (or not)
            record = StateRecord(poses[name].pose, held_now[name])
            own_states[name][tick] = record
            own_states[name].pop(tick - STATE_RECORD_TICKS, None)
            for other in slots:
                if other == name:
                    continue
                due = tick + 1 if drops is None else drops.state_due(other, name, tick, stamp_ns)
                if due is not None:
                    sent[other][name][tick] = (due, record)
                sent[other][name].pop(tick - 2 * STATE_RECORD_TICKS, None)
            formation = pushers[name].formation  # as decided up to the last tick
            said = (poses[name].pose, str(formation.mode), formation.unscanned)
            seen_due = (
                tick + 1 if drops is None else drops.state_due(WATCHER, name, tick, stamp_ns, lag=0)
            )
            if seen_due is not None:
                to_watcher[name][tick] = (seen_due, said)
            to_watcher[name].pop(tick - 2 * STATE_RECORD_TICKS, None)
        used: set[int | None] = set()
        for name, config in configs.items():
            heard = {
                other: {t: r for t, (due, r) in states.items() if due <= tick and t < tick}
                for other, states in sent[name].items()
            }
            received = heard[slots[config.partner_slot - 1]]
            newest = max(received, default=None)
            own = own_states[name]
            inputs = PusherInputs(
                tick=tick,
                own=poses[name].pose,
                box=boxes[name],
                own_previous=None if tick == 0 else own[tick - 1].pose,
                partner=None if newest is None else TimedPose(newest, received[newest].pose),
                partner_gone=False,
                joined_tick=0,
                perceptions=views[name],
                own_held=NOTHING_HELD if tick == 0 else own[tick - 1].held,
                partner_held=None if newest is None else received[newest].held,
                own_states=own,
                partner_states=received,
                peers={slot_of[o]: _peer(states) for o, states in heard.items()
                       if slot_of[o] in config.peer_slots()},
            )  # fmt: skip
            out = pusher_tick(config, inputs, pushers[name])
            pushers[name] = out.memory
            used.add(out.perception_tick)
            eq5_bad += not satisfies_eq5(out.wheels, robot.phi_max_radps)
            world.set_wheels(name, *out.wheels)
        apart += len(used) > 1
        gave_up = gave_up or any(
            _confirmed_without_partner(
                pushers[n], own_states[n], sent[n][slots[configs[n].partner_slot - 1]]
            )
            for n in slots
        )
        if apart == 0 and not gave_up:
            _check_confirmed(tick, pushers, confirmed)
        formation = pushers[slots[0]].formation
        mode = str(formation.mode)
        modes[mode] += 1
        if mode != last_mode:
            switches += 1
            last_mode = mode
        if keep_trace:
            trace.append((tick, mode, str(memory.mode)))
        prev_perception = watched.perception
        world.advance()

    return RunResult(
        scenario=sc.name,
        seed=seed,
        success=success,
        sim_time_s=world.tick * dt_s,
        ticks=world.tick,
        final_distance_m=world.distance_to_goal_m(),
        mean_deviation_m=deviation.mean_m,
        max_deviation_m=deviation.max_m,
        obstacle_collisions=world.obstacle_collisions,
        wheel_limit_violations=world.wheel_limit_violations,
        strategy_eq5_violations=eq5_bad,
        min_box_clearance_m=clearance.min_box_m,
        min_robot_clearance_m=clearance.min_any_robot_m,
        mode_switches=switches,
        wall_time_s=time.perf_counter() - wall0,
        perception_apart_ticks=apart,
        modes=modes,
        trace=trace,
    )


def _confirmed_without_partner(
    memory: PusherMemory,
    own: dict[int, StateRecord],
    received: dict[int, tuple[int, StateRecord]],
) -> bool:
    """Whether the confirmed chain has stepped a snapshot of a tick whose partner state has not
    come (it took it as lost): its tick is confirmed, the state is not among those received."""
    if memory.confirmed is None:
        return False
    tick = memory.confirmed.tick
    return tick >= 0 and tick in own and tick not in received


def _check_confirmed(
    tick: int, pushers: dict[str, PusherMemory], confirmed: dict[str, dict[int, FormationState]]
) -> None:
    """The k confirmed chains are one: equal formations after the same snapshot tick."""
    for name, memory in pushers.items():
        decided = memory.confirmed
        if decided is not None:
            confirmed[name][decided.tick] = decided.formation
    chains = list(confirmed.values())
    common = set.intersection(*(set(chain) for chain in chains))
    for snapshot_tick in sorted(common):
        formations = [chain.pop(snapshot_tick) for chain in chains]
        if any(f != formations[0] for f in formations[1:]):
            raise AssertionError(
                f"tick {tick}: the pushers' confirmed formations of snapshot {snapshot_tick} differ"
            )


def _start(sc: Scenario, robot_id: str) -> m.Pose2:
    spec = find(sc.team, robot_id)
    assert spec is not None
    return m.Pose2(x_m=spec.x_m, y_m=spec.y_m, theta_rad=spec.theta_rad)


def _peer(states: dict[int, StateRecord]) -> PeerInputs:
    """Another pusher of k > 2 as the strategy reads it (PusherInputs.peers)."""
    newest = max(states, default=None)
    if newest is None:
        return PeerInputs(latest=None, states=states)
    record = states[newest]
    return PeerInputs(latest=TimedPose(newest, record.pose), held=record.held, states=states)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("scenarios", nargs="*", help="shipped names or paths (default: all)")
    parser.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1")
    parser.add_argument("--noise", action="store_true", help="add moderate sensor noise")
    parser.add_argument("--turn-model", default=None)
    parser.add_argument("--gain", type=float, default=None, help="formation_gain")
    args = parser.parse_args(argv)
    names = args.scenarios or one_team_names()
    print(HEADER)
    for name in names:
        sc = load(name)
        strategy = sc.strategy
        if args.turn_model is not None:
            strategy = msgspec.structs.replace(strategy, turn_model=args.turn_model)
        if args.gain is not None:
            strategy = msgspec.structs.replace(strategy, formation_gain=args.gain)
        for seed in range(args.seeds):
            result = run(sc, seed, strategy=strategy, noise=MODERATE_NOISE if args.noise else None)
            print(result.row(), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
