"""The simulator's readings-to-messages step: what the world measures goes on the bus.

The world's sensors return the contract's messages already (stamped with the header made here),
so this module only orders them: per tick one burst of every robot's pose and sensors and the
clock tick, then the ground truth for the observers (and, in a disturbed world, what the world
does that nobody commanded, when it changes); once at the start, the static world.
"""

from __future__ import annotations

import math
from typing import Literal

from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from bus_schemas.scenario import Scenario
from bus_schemas.team import formation_team, robot_ids, with_capability
from pushwatch.bus.outbox import Outbox
from sim.metrics import (
    ClearanceTracker,
    DeviationTracker,
    DriveWithoutBoxTracker,
    FormationMembers,
)
from sim.world import AppliedPush, World


class SimPublisher:
    def __init__(
        self,
        out: Outbox,
        keys: RunKeys,
        world: World,
        scenario: Scenario,
        *,
        disturbed: bool,
        team: str = "",
    ) -> None:
        """``scenario``: the team's world; ``team``: its name in a world of several teams
        (its box, truck and robots are the world's of that name)."""
        self.out = out
        self.keys = keys
        self.world = world
        self.scenario = scenario
        self.team = team
        self.deviation = DeviationTracker()
        box, radius = scenario.box, scenario.robot.radius_m
        self.clearance = ClearanceTracker(world.obstacle_polygons(), box.width_m, box.depth_m, 0.0)
        self.without_box = DriveWithoutBoxTracker(box.width_m, box.depth_m, radius)
        # The box's distance to the truck on the last truth published: the verdict's final
        # distance, which stays finite when the run ends because the physics diverged.
        self.distance_to_goal_m = world.distance_to_goal_m(team)
        self.clock_mode: Literal["lockstep", "realtime"] = "lockstep"
        # A Disturbance message goes out at tick 0 and when what it says changes, only in a
        # world with disturbances; ``pushes_now`` are those beginning at the tick published.
        self.disturbed = disturbed
        self._last_disturbance: tuple[object, ...] | None = None
        self.pushes_now: list[AppliedPush] = []
        # Every robot's pose; a lidar and a camera for each that can watch, the box fan for each
        # that can push (the table form: the watcher's, then pusher_l's and pusher_r's).
        robots = scenario.team
        self.robots = robot_ids(robots)
        self.watchers = with_capability(robots, "watch")
        self.pushers = with_capability(robots, "push")
        # The formation's figures (deviation, drive without the box) are the pushers', all k
        # of them (pusher_1 … pusher_k: the deviation is from their centroid).
        self.formation = FormationMembers(formation_team(robots))
        # The team delivered (a world of several teams goes on for the others): its figures
        # (deviation, clearance, drive without the box, final distance) stay as at delivery,
        # as a one-team run's end there; its truth goes on.
        self.delivered = False
        self.sensor_keys = (
            *(keys.pose(robot) for robot in self.robots),
            *(key for robot in self.watchers for key in (keys.lidar(robot), keys.target(robot))),
            *(keys.box_sensing(robot) for robot in self.pushers),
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
                team=[m.TeamMember(id=robot.id, role=robot.role) for robot in sc.team],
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
        if self.disturbed:
            self._disturbance(tick, stamp)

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
        for robot in self.robots:
            key = keys.pose(robot)
            out.put(key, world.robot_pose(robot, out.header(key, tick, stamp)))
        for robot in self.watchers:
            key = keys.lidar(robot)
            out.put(key, world.lidar(robot, out.header(key, tick, stamp)))
            key = keys.target(robot)
            out.put(key, world.target(robot, out.header(key, tick, stamp)))
        for robot in self.pushers:
            key = keys.box_sensing(robot)
            out.put(key, world.box_sensing(robot, out.header(key, tick, stamp)))

    def clock_on(self, key: str) -> None:
        """The tick's clock on ``key`` too: the world's clock of a run of several teams."""
        self._clock(self.world.tick, self.world.sim_time_ns, key)

    def _clock(self, tick: int, stamp: int, key: str = "") -> None:
        key, out = key or self.keys.clock, self.out
        out.put(
            key,
            m.ClockTick(
                header=out.header(key, tick, stamp),
                sim_time_ns=stamp,
                control_period_ns=self.world.control_period_ns,
                clock=self.clock_mode,
            ),
        )

    def replaced(self, gone: str, robot: str) -> None:
        """``gone``'s pusher role went to ``robot``: the formation's figures are taken from
        it, once it touches the box (until then there is no formation to measure)."""
        self.formation.replaced(gone, robot)

    def _truth(self, tick: int, stamp: int) -> None:
        truth = self.world.truth(self.team)
        robots = {r.name: r for r in truth.robots}
        members = self.formation.members
        xy = {name: (robots[name].pose.x_m, robots[name].pose.y_m) for name in members}
        b = truth.box
        sampled = self.formation.sampled({name: r.box_contact for name, r in robots.items()})
        if sampled and not self.delivered:
            left, *between, right = (xy[name] for name in members)
            self.deviation.update((b.x_m, b.y_m), left, right, *between)
            self.without_box.update(b.x_m, b.y_m, b.theta_rad, xy)
        if not self.delivered:
            self.clearance.update(b.x_m, b.y_m, b.theta_rad, {})  # the box's; robots: collisions
        key = self.keys.truth
        distance = self.world.distance_to_goal_m(self.team)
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
                carried_off=list(self.world.carried_off),
            ),
        )
        if not self.delivered:
            self.distance_to_goal_m = distance

    def _disturbance(self, tick: int, stamp: int) -> None:
        state = self.world.disturbance()
        self.pushes_now = state.pushes
        robots = [
            m.RobotFloor(
                name=name,
                traction_mu=state.traction_mu[name],
                wheel_scale_l=state.wheel_scales[name][0],
                wheel_scale_r=state.wheel_scales[name][1],
            )
            for name in self.robots
        ]
        what = (state.box_ground_mu, tuple(robots))
        if not state.pushes and what == self._last_disturbance:
            return
        self._last_disturbance = what
        key = self.keys.disturbance
        self.out.put(
            key,
            m.Disturbance(
                header=self.out.header(key, tick, stamp),
                sim_time_ns=stamp,
                box_mass_kg=state.box_mass_kg,
                box_com_x_m=state.box_com_x_m,
                box_com_y_m=state.box_com_y_m,
                box_ground_mu=state.box_ground_mu,
                robots=robots,
                pushes=[
                    m.PushRecord(
                        source=p.source,
                        impulse_x_ns=p.impulse_x_ns,
                        impulse_y_ns=p.impulse_y_ns,
                        duration_s=p.duration_s,
                        point=m.Point(x_m=p.x_m, y_m=p.y_m),
                    )
                    for p in state.pushes
                ],
            ),
        )

    @property
    def min_clearance_m(self) -> float | None:
        """The box's smallest gap to an obstacle so far; None without obstacles."""
        gap = self.clearance.min_box_m
        return gap if math.isfinite(gap) else None
