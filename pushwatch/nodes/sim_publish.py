"""The simulator's readings-to-messages step: what the world measures goes on the bus.

The world's sensors return the contract's messages already (stamped with the header made here),
so this module only orders them: per tick one burst of every robot's pose and sensors and the
clock tick, then the ground truth for the observers; once at the start, the static world.
"""

from __future__ import annotations

import math
from typing import Literal

from bus_schemas import messages as m
from bus_schemas.keys import PUSHERS, ROBOTS, WATCHER, RunKeys
from bus_schemas.scenario import Scenario
from pushwatch.bus.outbox import Outbox
from sim.metrics import ClearanceTracker, DeviationTracker, DriveWithoutBoxTracker
from sim.world import World


class SimPublisher:
    def __init__(self, out: Outbox, keys: RunKeys, world: World, scenario: Scenario) -> None:
        self.out = out
        self.keys = keys
        self.world = world
        self.scenario = scenario
        self.deviation = DeviationTracker()
        box, radius = scenario.box, scenario.robot.radius_m
        self.clearance = ClearanceTracker(world.obstacle_polygons(), box.width_m, box.depth_m, 0.0)
        self.without_box = DriveWithoutBoxTracker(box.width_m, box.depth_m, radius)
        # The box's distance to the truck on the last truth published: the verdict's final
        # distance, which stays finite when the run ends because the physics diverged.
        self.distance_to_goal_m = world.distance_to_goal_m()
        self.clock_mode: Literal["lockstep", "realtime"] = "lockstep"
        self.sensor_keys = (
            *(keys.pose(robot) for robot in ROBOTS),
            keys.lidar(WATCHER),
            keys.target(WATCHER),
            *(keys.box_sensing(robot) for robot in PUSHERS),
        )

    def world_description(self) -> None:
        """The static world, for recorders and viewers (agents never read it)."""
        sc, key = self.scenario, self.keys.world
        polygons = [
            m.Polygon(vertices=[m.Point(x_m=x, y_m=y) for x, y in poly])
            for poly in self.world.obstacle_polygons()
        ]
        self.out.put(
            key,
            m.WorldDescription(
                header=self.out.header(key, 0, 0),
                scenario=sc.name,
                obstacles=polygons,
                box_width_m=sc.box.width_m,
                box_depth_m=sc.box.depth_m,
                truck_width_m=sc.truck.width_m,
                truck_depth_m=sc.truck.depth_m,
                robot_radius_m=sc.robot.radius_m,
                goal_distance_m=sc.sim.goal_distance_m,
                phi_max_radps=sc.robot.phi_max_radps,
                control_period_ns=self.world.control_period_ns,
            ),
        )

    def tick(self, clock: Literal["lockstep", "realtime"]) -> None:
        """The tick's sensors and clock in one burst, then the ground truth.

        The truth is built after the burst has left: only observers (recorder, progress) read
        it, and inside the burst its building (poses, deviation, the message) held back every
        sensor put, which the agents wait for.
        """
        tick, stamp = self.world.tick, self.world.sim_time_ns
        self.clock_mode = clock
        with self.out.burst():
            self._sensors(tick, stamp)
            self._clock(tick, stamp)
        self._truth(tick, stamp)

    def reask(self) -> None:
        """The tick in progress once more, for agents back from a lost link that may have missed
        it: every reading as it was (the same bytes, the same numbers), then a clock tick of the
        same tick numbered anew, which tells an agent that had answered to answer again (its
        answer may be what the cut lost)."""
        with self.out.burst():
            self.out.resend(self.sensor_keys)
            self._clock(self.world.tick, self.world.sim_time_ns)

    def _sensors(self, tick: int, stamp: int) -> None:
        world, keys, out = self.world, self.keys, self.out
        for robot in ROBOTS:
            key = keys.pose(robot)
            out.put(key, world.robot_pose(robot, out.header(key, tick, stamp)))
        key = keys.lidar(WATCHER)
        out.put(key, world.lidar(WATCHER, out.header(key, tick, stamp)))
        key = keys.target(WATCHER)
        out.put(key, world.target(WATCHER, out.header(key, tick, stamp)))
        for robot in PUSHERS:
            key = keys.box_sensing(robot)
            out.put(key, world.box_sensing(robot, out.header(key, tick, stamp)))

    def _clock(self, tick: int, stamp: int) -> None:
        key, out = self.keys.clock, self.out
        out.put(
            key,
            m.ClockTick(
                header=out.header(key, tick, stamp),
                sim_time_ns=stamp,
                control_period_ns=self.world.control_period_ns,
                clock=self.clock_mode,
            ),
        )

    def _truth(self, tick: int, stamp: int) -> None:
        truth = self.world.truth()
        robots = {r.name: r for r in truth.robots}
        left, right = robots[PUSHERS[0]].pose, robots[PUSHERS[1]].pose
        self.deviation.update(
            (truth.box.x_m, truth.box.y_m), (left.x_m, left.y_m), (right.x_m, right.y_m)
        )
        b, pushers = (
            truth.box,
            {PUSHERS[0]: (left.x_m, left.y_m), PUSHERS[1]: (right.x_m, right.y_m)},
        )
        self.clearance.update(b.x_m, b.y_m, b.theta_rad, {})  # the box's; robots: collisions
        self.without_box.update(b.x_m, b.y_m, b.theta_rad, pushers)
        key = self.keys.truth
        distance = self.world.distance_to_goal_m()
        self.out.put(
            key,
            m.GroundTruth(
                header=self.out.header(key, tick, stamp),
                sim_time_ns=stamp,
                box=truth.box,
                truck=truth.truck,
                robots=truth.robots,
                deviation_m=self.deviation.current_m,
                distance_to_goal_m=distance,
            ),
        )
        self.distance_to_goal_m = distance

    @property
    def min_clearance_m(self) -> float | None:
        """The box's smallest gap to an obstacle so far; None without obstacles."""
        gap = self.clearance.min_box_m
        return gap if math.isfinite(gap) else None
