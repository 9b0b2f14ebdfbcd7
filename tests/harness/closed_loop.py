"""A single-process closed loop: the pymunk world and the pure strategy, no bus.

It keeps the information discipline of the distributed run (DESIGN.md): the watcher acts on its
own pose and sensors of tick k; the pushers decide at tick k from *both* pushers' poses of tick
k−1 and the watcher's perception of tick k−1 (that is what lockstep over the bus delivers: the
partner's state and the perception are published one tick before they are used), plus their own
box sensing of tick k. Nobody reads ground truth except the metrics.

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
    BoxView,
    FormationState,
    PerceptionView,
    Pose,
    Scan,
    Sighting,
    formation_step,
    initial_formation_state,
    initial_watcher_memory,
    pusher_wheels,
    watcher_perceive,
    watcher_perception,
    watcher_step,
)
from agents.strategy.wheels import satisfies_eq5
from bus_schemas.keys import PUSHER_LEFT, PUSHER_RIGHT, WATCHER
from bus_schemas.scenario import NoiseSpec, Scenario, StrategyParams, builtin_names, load
from sim.metrics import ClearanceTracker, DeviationTracker
from sim.world import World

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


def _pose(reading: tuple[float, float, float]) -> Pose:
    return Pose(reading[0], reading[1], reading[2])


def run(
    scenario: Scenario | str,
    seed: int = 0,
    *,
    strategy: StrategyParams | None = None,
    noise: NoiseSpec | None = None,
    max_time_s: float | None = None,
    keep_trace: bool = False,
    perception_lost: Callable[[int], bool] | None = None,
) -> RunResult:
    """One run. ``perception_lost(tick)`` True withholds the perception from the pushers at that
    tick, as a dropped or late message would (they must stop, then resume)."""
    sc = load(scenario) if isinstance(scenario, str) else scenario
    if strategy is not None:
        sc = msgspec.structs.replace(sc, strategy=strategy)
    if noise is not None:
        sc = msgspec.structs.replace(sc, noise=noise)
    if max_time_s is not None:
        sc = msgspec.structs.replace(sc, sim=msgspec.structs.replace(sc.sim, max_time_s=max_time_s))
    params, robot, box, sensors = sc.strategy, sc.robot, sc.box, sc.sensors
    world = World(sc, seed)
    dt_s = 1.0 / sc.sim.control_hz
    max_ticks = int(sc.sim.max_time_s * sc.sim.control_hz)

    deviation = DeviationTracker()
    clearance = ClearanceTracker(
        world.obstacle_polygons(), box.width_m, box.depth_m, robot.radius_m
    )
    memory = initial_watcher_memory(params)
    start = sc.robots
    formation: dict[str, FormationState] = {
        name: initial_formation_state(
            Pose(start.pusher_l.x_m, start.pusher_l.y_m, start.pusher_l.theta_rad),
            Pose(start.pusher_r.x_m, start.pusher_r.y_m, start.pusher_r.theta_rad),
        )
        for name in (PUSHER_LEFT, PUSHER_RIGHT)
    }
    prev_poses: dict[str, Pose] | None = None
    prev_perception: PerceptionView | None = None
    modes: Counter[str] = Counter()
    trace: list[tuple[int, str, str]] = []
    switches = 0
    eq5_bad = 0
    last_mode = ""
    success = False
    wall0 = time.perf_counter()
    while True:
        tick = world.tick
        truth = world.truth()
        robots = {r.name: r.pose for r in truth.robots}
        deviation.update(
            (truth.box.x_m, truth.box.y_m),
            (robots[PUSHER_LEFT].x_m, robots[PUSHER_LEFT].y_m),
            (robots[PUSHER_RIGHT].x_m, robots[PUSHER_RIGHT].y_m),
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

        poses = {name: _pose(world.pose(name)) for name in (WATCHER, PUSHER_LEFT, PUSHER_RIGHT)}
        # --- watcher: own pose and sensors of this tick
        lidar = world.lidar(WATCHER)
        seen = world.target(WATCHER)
        memory = watcher_perceive(
            memory,
            poses[WATCHER],
            Scan(*lidar),
            Sighting(*seen),
            tick,
            dt_s,
            params,
        )
        w_wheels, memory = watcher_step(memory, poses[WATCHER], params, robot, sensors)
        world.set_wheels(WATCHER, *w_wheels)
        eq5_bad += not satisfies_eq5(w_wheels, robot.phi_max_radps)

        # --- pushers: poses and perception of the previous tick, own box sensing of this one
        for name, side in ((PUSHER_LEFT, "left"), (PUSHER_RIGHT, "right")):
            partner_name = PUSHER_RIGHT if name == PUSHER_LEFT else PUSHER_LEFT
            if prev_poses is None:
                state = formation_step(
                    formation[name],
                    poses[PUSHER_LEFT],
                    poses[PUSHER_RIGHT],
                    None,
                    params,
                    robot,
                    box,
                )
                own, partner = poses[name], poses[partner_name]
            else:
                lost = perception_lost is not None and perception_lost(tick)
                state = formation_step(
                    formation[name],
                    prev_poses[PUSHER_LEFT],
                    prev_poses[PUSHER_RIGHT],
                    None if lost else prev_perception,
                    params,
                    robot,
                    box,
                )
                own, partner = prev_poses[name], prev_poses[partner_name]
            formation[name] = state
            view = BoxView(*world.box_sensing(name))
            wheels = pusher_wheels(state, side, own, partner, view, params, robot, box)  # type: ignore[arg-type]
            eq5_bad += not satisfies_eq5(wheels, robot.phi_max_radps)
            world.set_wheels(name, *wheels)
        if formation[PUSHER_LEFT] != formation[PUSHER_RIGHT]:
            raise AssertionError(f"tick {tick}: the pushers disagree on the formation state")
        mode = str(formation[PUSHER_LEFT].mode)
        modes[mode] += 1
        if mode != last_mode:
            switches += 1
            last_mode = mode
        if keep_trace:
            trace.append((tick, mode, str(memory.mode)))
        prev_poses = poses
        prev_perception = watcher_perception(memory)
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
        modes=modes,
        trace=trace,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("scenarios", nargs="*", help="shipped names or paths (default: all)")
    parser.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1")
    parser.add_argument("--noise", action="store_true", help="add moderate sensor noise")
    parser.add_argument("--turn-model", default=None)
    parser.add_argument("--gain", type=float, default=None, help="formation_gain")
    args = parser.parse_args(argv)
    names = args.scenarios or builtin_names()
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
