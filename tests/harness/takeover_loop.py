"""Taking a role over, in one process: the pymunk world and the pure ticks, no bus (issue 14).

The world has the paper's three bodies; here one of them plays a spare that has just won a role,
started wherever the test puts it, as the wiring will run it (one tick of delay on everything a
robot hears from another, as closed_loop.py):

* ``run_pusher_takeover``: the right pusher's body starts as a spare off the box. It runs
  ``takeover_tick`` (the vacant role's station is the scenario's right pusher start, the partner's
  pose comes from the left pusher's state of the tick before) until it reports docked, then
  ``pusher_tick`` as the right pusher. The left pusher runs ``pusher_tick`` with the hold of
  vacancy.py, fed by the spare's state mode of the tick before; the watcher holds while a pusher
  is missing (watcher_tick's ``pushers_gone``), as it does today, and maps.
* ``run_watcher_takeover``: the watcher's body starts anywhere with an empty map and runs
  ``watcher_takeover_tick`` towards the watcher's station; the pushers run ``pusher_tick``.

Nobody reads ground truth but the metrics. As a script it prints the takeover figures:
``.venv/bin/python -m tests.harness.takeover_loop``.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, replace

import msgspec

from agents.strategy import (
    HELD_WINDOW_TICKS,
    NOTHING_HELD,
    HeldPerceptions,
    PerceptionView,
    PusherConfig,
    PusherInputs,
    PusherMemory,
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
from agents.strategy.takeover import (
    TakeoverConfig,
    TakeoverInputs,
    TakeoverMemory,
    TakeoverMode,
    takeover_tick,
)
from agents.strategy.vacancy import Hold, PusherRoleStatus, formation_hold
from agents.strategy.watcher_takeover import (
    WatcherTakeoverMemory,
    initial_watcher_takeover_memory,
    watcher_takeover_tick,
)
from agents.strategy.wheels import WheelSpeeds, satisfies_eq5
from bus_schemas import messages as m
from bus_schemas.keys import PUSHER_LEFT, PUSHER_RIGHT, PUSHERS, WATCHER
from bus_schemas.scenario import InitialPose, NoiseSpec, Scenario, load
from sim.metrics import DeviationTracker
from sim.world import World
from tests.harness.closed_loop import MODERATE_NOISE, SIDES, Readings

SPARE = PUSHER_RIGHT  # the body that plays the spare in run_pusher_takeover


@dataclass
class TakeoverResult:
    success: bool
    sim_time_s: float
    obstacle_collisions: int
    wheel_limit_violations: int  # the world's count (commands outside [0, φ̇_MAX])
    strategy_eq5_violations: int  # wheel speeds a tick returned outside [0, φ̇_MAX]
    docked_tick: int | None = None  # pusher takeover: the tick the spare reported docked
    reformed_tick: int | None = None  # ... the first tick both pushed again
    min_partner_gap_m: float = math.inf  # the spare's surface to the partner's, before docking
    touched_box_before_dock: bool = False
    box_moved_m: float = 0.0  # the box's centre, from the start to the dock tick
    box_turned_rad: float = 0.0
    left_moved_while_held_m: float = 0.0  # the partner's largest excursion while it held
    mean_deviation_after_m: float = 0.0  # box–virtual robot, from the re-forming on
    max_deviation_after_m: float = 0.0
    events: list[tuple[int, str, str, str]] = field(default_factory=list)  # tick, robot, kind
    ready_tick: int | None = None  # watcher takeover: the tick it reached its station
    box_moved_before_ready_m: float = 0.0
    map_points: tuple[m.Point, ...] = ()  # the new watcher's map at the end


def _dist(a: m.Pose2, b: m.Pose2) -> float:
    return math.hypot(a.x_m - b.x_m, a.y_m - b.y_m)


def _with_start(sc: Scenario, robot: str, start: InitialPose) -> Scenario:
    robots = msgspec.structs.replace(sc.robots, **{robot: start})
    return msgspec.structs.replace(sc, robots_as_written=robots)


def _pose(p: InitialPose) -> m.Pose2:
    return m.Pose2(x_m=p.x_m, y_m=p.y_m, theta_rad=p.theta_rad)


def _pusher_configs(sc: Scenario) -> dict[str, PusherConfig]:
    start_l, start_r = _pose(sc.robots.pusher_l), _pose(sc.robots.pusher_r)
    return {
        name: PusherConfig(
            side=side,
            start_left=start_l,
            start_right=start_r,
            params=sc.strategy,
            robot=sc.robot,
            box=sc.box,
            control_hz=sc.sim.control_hz,
            map_allowance_m=map_allowance_m(sc.noise, sc.sensors, sc.strategy.map_resolution_m),
            heading_sigma_rad=sc.noise.pose_sigma_rad,
        )
        for name, side in SIDES
    }


class _Perceptions:
    """Every perception reaches both pushers a tick after the watcher shared it (no loss)."""

    def __init__(self) -> None:
        self.views: dict[str, dict[int, PerceptionView]] = {n: {} for n in PUSHERS}
        self.announced: dict[str, HeldPerceptions] | None = None
        self.newest: PerceptionView | None = None

    def deliver(self, tick: int, previous: PerceptionView | None) -> dict[str, HeldPerceptions]:
        if previous is not None:
            self.newest = previous
            for name in PUSHERS:
                self.views[name][tick - 1] = previous
                self.views[name].pop(tick - 1 - 2 * HELD_WINDOW_TICKS, None)
        return {
            name: held_perceptions(t for t in self.views[name] if t >= tick - 1 - HELD_WINDOW_TICKS)
            for name in PUSHERS
        }

    def inputs(
        self,
        name: str,
        tick: int,
        own: m.RobotPose,
        box: m.BoxSensing,
        previous: dict[str, m.Pose2] | None,
        joined_tick: int = 0,
    ) -> PusherInputs:
        partner = PUSHER_RIGHT if name == PUSHER_LEFT else PUSHER_LEFT
        return PusherInputs(
            tick=tick,
            own=own.pose,
            box=box,
            own_previous=None if previous is None else previous[name],
            partner=None if previous is None else TimedPose(tick - 1, previous[partner]),
            partner_gone=False,
            joined_tick=joined_tick,
            perceptions=self.views[name],
            own_held=NOTHING_HELD if self.announced is None else self.announced[name],
            partner_held=None if self.announced is None else self.announced[partner],
        )


def run_pusher_takeover(
    spare_start: InitialPose,
    seed: int = 0,
    *,
    scenario: Scenario | str = "paper_static",
    noise: NoiseSpec | None = None,
    max_time_s: float = 150.0,
) -> TakeoverResult:
    """The right pusher's role taken over by a spare started at ``spare_start``."""
    base = load(scenario) if isinstance(scenario, str) else scenario
    if noise is not None:
        base = msgspec.structs.replace(base, noise=noise)
    base = msgspec.structs.replace(
        base, sim=msgspec.structs.replace(base.sim, max_time_s=max_time_s)
    )
    configs = _pusher_configs(base)  # the formation's start postures, as every pusher knows
    station = _pose(base.robots.pusher_r)
    sc = _with_start(base, SPARE, spare_start)
    world = World(sc, seed)
    robot = sc.robot
    spacing = configs[PUSHER_LEFT].initial_formation().spacing_m
    take_config = TakeoverConfig.for_pair("right", spacing, robot, sc.box)
    take = TakeoverMemory()
    watcher_config = WatcherConfig(params=sc.strategy, robot=robot, sensors=sc.sensors)
    watcher = initial_watcher_memory(sc.strategy)
    pushers: dict[str, PusherMemory] = {PUSHER_LEFT: initial_pusher_memory(configs[PUSHER_LEFT])}
    readings, feed = Readings(), _Perceptions()
    result = TakeoverResult(False, 0.0, 0, 0, 0)
    previous: dict[str, m.Pose2] | None = None
    prev_watcher: m.Pose2 | None = None
    prev_perception: PerceptionView | None = None
    spare_mode: str | None = None  # the spare's state of the tick before
    joined = -1
    deviation = DeviationTracker()
    box0 = world.truth().box
    left0: m.Pose2 | None = None
    dt_s = 1.0 / sc.sim.control_hz
    max_ticks = int(sc.sim.max_time_s * sc.sim.control_hz)

    def command(name: str, wheels: WheelSpeeds) -> None:
        result.strategy_eq5_violations += not satisfies_eq5(wheels, robot.phi_max_radps)
        world.set_wheels(name, *wheels)

    while True:
        tick = world.tick
        poses, scan, seen, boxes = readings.read(world)
        truth = world.truth()
        bodies = {r.name: r for r in truth.robots}
        if result.docked_tick is None:
            gap = _dist(bodies[SPARE].pose, bodies[PUSHER_LEFT].pose) - 2 * robot.radius_m
            result.min_partner_gap_m = min(result.min_partner_gap_m, gap)
            result.touched_box_before_dock |= bodies[SPARE].box_contact and take.mode not in (
                TakeoverMode.DOCK,
            )
            left0 = left0 or bodies[PUSHER_LEFT].pose
            result.left_moved_while_held_m = max(
                result.left_moved_while_held_m, _dist(left0, bodies[PUSHER_LEFT].pose)
            )
        if result.reformed_tick is not None:
            lp, rp = bodies[PUSHER_LEFT].pose, bodies[SPARE].pose
            deviation.update((truth.box.x_m, truth.box.y_m), (lp.x_m, lp.y_m), (rp.x_m, rp.y_m))
        if world.goal_reached():
            result.success = True
            break
        if tick >= max_ticks:
            break

        gone = () if result.docked_tick is not None else (PUSHER_RIGHT,)
        watched = watcher_tick(
            watcher_config, tick, WatcherReadings(poses[WATCHER].pose, scan, seen, dt_s), gone,
            watcher,
        )  # fmt: skip
        watcher = watched.memory
        command(WATCHER, watched.wheels)

        held_now = feed.deliver(tick, prev_perception)
        hold = formation_hold(True, (PusherRoleStatus("pusher_2", "spare", spare_mode),))
        left_in = feed.inputs(PUSHER_LEFT, tick, poses[PUSHER_LEFT], boxes[PUSHER_LEFT], previous)
        left = pusher_tick(configs[PUSHER_LEFT], _with_hold(left_in, hold), pushers[PUSHER_LEFT])
        pushers[PUSHER_LEFT] = left.memory
        result.events += [(tick, PUSHER_LEFT, e.kind, e.detail) for e in left.events]
        if left.events and any(e.kind == "formation_reformed" for e in left.events):
            result.reformed_tick = tick
        command(PUSHER_LEFT, left.wheels)

        if result.docked_tick is None:
            taken = takeover_tick(
                take_config,
                TakeoverInputs(
                    tick=tick,
                    own=poses[SPARE].pose,
                    fan=boxes[SPARE],
                    partner=None if previous is None else previous[PUSHER_LEFT],
                    station=station,
                    obstacle_points=() if feed.newest is None else feed.newest.obstacle_points,
                    others=() if prev_watcher is None else (prev_watcher,),
                ),
                take,
            )
            take = taken.memory
            spare_mode = taken.mode
            result.events += [(tick, SPARE, e.kind, e.detail) for e in taken.events]
            if take.docked_tick is not None:
                result.docked_tick = tick
                result.box_moved_m = _dist(box0, truth.box)
                result.box_turned_rad = abs(
                    math.remainder(truth.box.theta_rad - box0.theta_rad, 2 * math.pi)
                )
                joined = tick + 1
                pushers[SPARE] = initial_pusher_memory(configs[SPARE])
            command(SPARE, taken.wheels)
        else:
            right_in = feed.inputs(SPARE, tick, poses[SPARE], boxes[SPARE], previous, joined)
            right = pusher_tick(configs[SPARE], right_in, pushers[SPARE])
            pushers[SPARE] = right.memory
            spare_mode = str(right.memory.formation.mode)
            result.events += [(tick, SPARE, e.kind, e.detail) for e in right.events]
            command(SPARE, right.wheels)

        previous = {name: poses[name].pose for name in PUSHERS}
        prev_watcher = poses[WATCHER].pose
        prev_perception = watched.perception
        feed.announced = held_now
        world.advance()

    result.sim_time_s = world.tick * dt_s
    result.obstacle_collisions = world.obstacle_collisions
    result.wheel_limit_violations = world.wheel_limit_violations
    result.mean_deviation_after_m = deviation.mean_m
    result.max_deviation_after_m = deviation.max_m
    return result


def _with_hold(inputs: PusherInputs, hold: Hold) -> PusherInputs:
    return replace(inputs, hold=hold)


def run_watcher_takeover(
    watcher_start: InitialPose,
    seed: int = 0,
    *,
    scenario: Scenario | str = "paper_static",
    noise: NoiseSpec | None = None,
    max_time_s: float = 150.0,
) -> TakeoverResult:
    """The watcher's role taken over at tick 0 by a robot started at ``watcher_start`` with an
    empty map; its station is the scenario's watcher start (ahead of the box)."""
    base = load(scenario) if isinstance(scenario, str) else scenario
    if noise is not None:
        base = msgspec.structs.replace(base, noise=noise)
    base = msgspec.structs.replace(
        base, sim=msgspec.structs.replace(base.sim, max_time_s=max_time_s)
    )
    station = _pose(base.robots.watcher)
    sc = _with_start(base, WATCHER, watcher_start)
    world = World(sc, seed)
    robot = sc.robot
    configs = _pusher_configs(sc)
    watcher_config = WatcherConfig(params=sc.strategy, robot=robot, sensors=sc.sensors)
    watcher: WatcherTakeoverMemory = initial_watcher_takeover_memory(sc.strategy)
    pushers = {name: initial_pusher_memory(c) for name, c in configs.items()}
    readings, feed = Readings(), _Perceptions()
    result = TakeoverResult(False, 0.0, 0, 0, 0)
    previous: dict[str, m.Pose2] | None = None
    prev_perception: PerceptionView | None = None
    box0 = world.truth().box
    dt_s = 1.0 / sc.sim.control_hz
    max_ticks = int(sc.sim.max_time_s * sc.sim.control_hz)
    deviation = DeviationTracker()
    while True:
        tick = world.tick
        poses, scan, seen, boxes = readings.read(world)
        truth = world.truth()
        bodies = {r.name: r.pose for r in truth.robots}
        lp, rp = bodies[PUSHER_LEFT], bodies[PUSHER_RIGHT]
        deviation.update((truth.box.x_m, truth.box.y_m), (lp.x_m, lp.y_m), (rp.x_m, rp.y_m))
        if result.ready_tick is None:
            result.box_moved_before_ready_m = max(
                result.box_moved_before_ready_m, _dist(box0, truth.box)
            )
        if world.goal_reached():
            result.success = True
            break
        if tick >= max_ticks:
            break
        formation = () if previous is None else tuple(previous[n] for n in PUSHERS)
        out = watcher_takeover_tick(
            watcher_config, sc.box, tick, WatcherReadings(poses[WATCHER].pose, scan, seen, dt_s),
            station, formation, watcher,
        )  # fmt: skip
        watcher = out.memory
        result.events += [(tick, WATCHER, kind, detail) for kind, detail in out.events]
        if watcher.ready_tick is not None and result.ready_tick is None:
            result.ready_tick = watcher.ready_tick
        result.strategy_eq5_violations += not satisfies_eq5(out.output.wheels, robot.phi_max_radps)
        world.set_wheels(WATCHER, *out.output.wheels)
        held_now = feed.deliver(tick, prev_perception)
        for name, config in configs.items():
            done = pusher_tick(
                config, feed.inputs(name, tick, poses[name], boxes[name], previous), pushers[name]
            )
            pushers[name] = done.memory
            result.strategy_eq5_violations += not satisfies_eq5(done.wheels, robot.phi_max_radps)
            world.set_wheels(name, *done.wheels)
        previous = {name: poses[name].pose for name in PUSHERS}
        prev_perception = out.output.perception
        feed.announced = held_now
        world.advance()
    result.sim_time_s = world.tick * dt_s
    result.obstacle_collisions = world.obstacle_collisions
    result.wheel_limit_violations = world.wheel_limit_violations
    result.mean_deviation_after_m = deviation.mean_m
    result.max_deviation_after_m = deviation.max_m
    result.map_points = prev_perception.obstacle_points if prev_perception else ()
    return result


def turned(scenario: str, theta_rad: float) -> Scenario:
    """``scenario`` with the box and its three robots turned by ``theta_rad`` about the box's
    centre (the truck and obstacles stay): the formation starts facing another way."""
    sc = load(scenario)
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    bx, by = sc.box.x_m, sc.box.y_m

    def turn(p: InitialPose) -> InitialPose:
        dx, dy = p.x_m - bx, p.y_m - by
        return InitialPose(
            x_m=bx + c * dx - s * dy, y_m=by + s * dx + c * dy, theta_rad=p.theta_rad + theta_rad
        )

    robots = sc.robots
    starts = msgspec.structs.replace(
        robots, watcher=turn(robots.watcher), pusher_l=turn(robots.pusher_l),
        pusher_r=turn(robots.pusher_r),
    )  # fmt: skip
    box = msgspec.structs.replace(sc.box, theta_rad=sc.box.theta_rad + theta_rad)
    return msgspec.structs.replace(sc, robots_as_written=starts, box_as_written=box)


def main() -> int:
    """A table of pusher takeovers: spare start, time to dock, deviation after re-forming."""
    starts = {
        "behind-right (-3,-2, 0)": InitialPose(x_m=-3.0, y_m=-2.0, theta_rad=0.0),
        "behind-left (-3, 2, 0)": InitialPose(x_m=-3.0, y_m=2.0, theta_rad=0.0),
        "right (0,-3, pi/2)": InitialPose(x_m=0.0, y_m=-3.0, theta_rad=math.pi / 2),
        "ahead-right (2.5,-2, pi)": InitialPose(x_m=2.5, y_m=-2.0, theta_rad=math.pi),
        "behind, away (-2, 0, pi)": InitialPose(x_m=-2.0, y_m=0.0, theta_rad=math.pi),
    }
    print(f"{'spare start':<26} {'seed':>4} {'dock_s':>6} {'gap_m':>6} {'box_mm':>6} "
          f"{'dev_mm':>6} {'max_mm':>6} {'ok':>3} {'time_s':>6}")  # fmt: skip
    for label, start in starts.items():
        for seed, noise in ((0, None), (1, MODERATE_NOISE)):
            r = run_pusher_takeover(start, seed, noise=noise)
            dock = "-" if r.docked_tick is None else f"{r.docked_tick / 10:.1f}"
            print(
                f"{label:<26} {seed:>4} {dock:>6} {r.min_partner_gap_m:6.2f} "
                f"{r.box_moved_m * 1e3:6.1f} {r.mean_deviation_after_m * 1e3:6.1f} "
                f"{r.max_deviation_after_m * 1e3:6.1f} {'yes' if r.success else 'NO':>3} "
                f"{r.sim_time_s:6.1f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
