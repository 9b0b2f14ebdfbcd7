"""The simulator process: integrates the world and is the clock of the run.

Per control tick k it publishes every robot's own pose and sensor readings, the clock tick and
then the ground truth; it then waits for the wheel commands of tick k (lockstep) or for the wall
clock (realtime), applies them and advances the physics by one control period.

In lockstep it waits for a command from every agent that is alive (liveliness). An agent that
dies is no longer waited for, and its robot is stopped, as a real driver stops a robot whose
commands time out. A wall-clock deadline is the last resort against a hung agent; when it trips
the run reports that it is no longer deterministic.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import time
from dataclasses import dataclass, field
from typing import Literal

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import PUSHERS, ROBOTS, SIMULATOR, WATCHER, RunKeys
from bus_schemas.scenario import Scenario, ScenarioError, load
from pushwatch.bus import process
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.zenoh_bus import Bus, open_bus
from pushwatch.faults.schedule import ProcessTimeline
from pushwatch.nodes.process_faults import ProcessFaultError, ProcessFaults
from sim.metrics import DeviationTracker
from sim.world import World

Clock = Literal["lockstep", "realtime"]

STARTUP_TIMEOUT_S = 60.0
LOCKSTEP_DEADLINE_S = 10.0  # far beyond any loaded machine's tick; tripping it is a failure mode
COMMAND_TIMEOUT_S = 0.5  # realtime: a robot whose last command is older than this is stopped
SUMMARY_LINGER_S = 0.3  # let the summary reach subscribers before the session closes


@dataclass
class Options:
    scenario: Scenario
    keys: RunKeys
    seed: int
    clock: Clock
    rate: float
    wait_for: tuple[str, ...]
    lockstep_deadline_s: float = LOCKSTEP_DEADLINE_S
    process_faults: ProcessTimeline | None = None  # the plan's kill/freeze steps, if any


@dataclass
class Commands:
    """The latest wheel command per robot, and which tick it answers."""

    latest: dict[str, m.WheelCommand] = field(default_factory=dict)
    arrived: asyncio.Event = field(default_factory=asyncio.Event)
    rejected: int = 0
    current_tick: int = 0  # the tick the simulator has published and waits on

    def on_message(self, key: str, payload: bytes) -> None:
        try:
            cmd = codec.decode(m.WheelCommand, payload)
        except codec.DecodeError:
            self.rejected += 1
            return
        robot = key.split("/")[-2]
        if cmd.robot != robot or robot not in ROBOTS or cmd.header.tick > self.current_tick:
            self.rejected += 1  # someone else's robot, or an answer to a tick not yet asked
            return
        previous = self.latest.get(robot)
        if previous is None or cmd.header.tick >= previous.header.tick:
            self.latest[robot] = cmd
        self.arrived.set()

    def answered(self, robot: str, tick: int) -> bool:
        cmd = self.latest.get(robot)
        return cmd is not None and cmd.header.tick >= tick


@dataclass
class Liveness:
    alive: set[str] = field(default_factory=set)
    changed: asyncio.Event = field(default_factory=asyncio.Event)
    lost: list[str] = field(default_factory=list)

    def on_change(self, key: str, alive: bool) -> None:
        name = key.rsplit("/", 1)[-1]
        if alive:
            self.alive.add(name)
        elif name in self.alive:
            self.alive.discard(name)
            self.lost.append(name)
        self.changed.set()


class Simulator:
    def __init__(self, bus: Bus, opts: Options) -> None:
        self.bus = bus
        self.opts = opts
        self.keys = opts.keys
        self.world = World(opts.scenario, opts.seed)
        self.pub = Outbox(bus, SIMULATOR)
        # A command arriving and a liveliness change wake the same waiter (wait_for_commands).
        self.wake = asyncio.Event()
        self.commands = Commands(arrived=self.wake)
        self.liveness = Liveness(changed=self.wake)
        self.deviation = DeviationTracker()
        self.deterministic = opts.clock == "lockstep"
        self.collisions_reported = 0
        self.agents_lost: list[str] = []
        self.unresponsive: set[str] = set()  # missed a lockstep deadline; not waited for
        self.nemesis: ProcessFaults | None = None
        if opts.process_faults is not None:
            self.nemesis = ProcessFaults(
                bus,
                self.keys,
                opts.process_faults,
                lockstep=opts.clock == "lockstep",
                alive=self.liveness.alive,
                on_alive=self.liveness.on_change,
                emit=self.process_fault_event,
            )

    # ---- bus wiring
    def wire(self) -> None:
        for robot in ROBOTS:
            self.bus.subscribe(self.keys.command(robot), self.commands.on_message)
        self.bus.watch_alive(self.keys.all_alive, self.liveness.on_change)
        if self.nemesis is not None:
            self.nemesis.wire()
        self.bus.declare_alive(self.keys.alive(SIMULATOR))

    async def wait_for_team(self) -> None:
        """Until every agent (and whatever --wait-for names) holds its liveliness token.

        The subscription reports tokens as they come; a query every second as well, because a
        token declared while the subscription's history was being fetched could be missed.
        """
        needed = set(ROBOTS) | set(self.opts.wait_for)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not needed <= self.liveness.alive:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                missing = ", ".join(sorted(needed - self.liveness.alive))
                raise process.Failed(f"timed out waiting for {missing} to come alive")
            self.liveness.changed.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.liveness.changed.wait(), min(1.0, remaining))
            if not needed <= self.liveness.alive:
                for key in await self.bus.query_alive(self.keys.all_alive):
                    self.liveness.on_change(key, True)

    # ---- one tick
    @property
    def stamp_ns(self) -> int:
        return self.world.sim_time_ns

    def publish_world(self) -> None:
        sc = self.opts.scenario
        key = self.keys.world
        polygons = [
            m.Polygon(vertices=[m.Point(x_m=x, y_m=y) for x, y in poly])
            for poly in self.world.obstacle_polygons()
        ]
        self.pub.put(
            key,
            m.WorldDescription(
                header=self.pub.header(key, 0, 0),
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

    def event(self, kind: str, detail: str) -> None:
        self.pub.event(self.keys.events(SIMULATOR), self.world.tick, self.stamp_ns, kind, detail)

    def process_fault_event(self, kind: str, detail: str) -> None:
        """A kill/restart/freeze/resume step, on faults/sim like every injected fault."""
        self.pub.event(self.keys.faults(SIMULATOR), self.world.tick, self.stamp_ns, kind, detail)

    def publish_sensors(self) -> None:
        """The tick's sensors and clock in one burst, then the ground truth.

        The truth is built after the burst has left: only observers (recorder, progress) read
        it, and inside the burst its building (poses, deviation, the message) held back every
        sensor put, which the agents wait for.
        """
        tick, stamp = self.world.tick, self.stamp_ns
        with self.pub.burst():
            self._publish_sensors(tick, stamp)
        self._publish_truth(tick, stamp)

    def _publish_sensors(self, tick: int, stamp: int) -> None:
        for robot in ROBOTS:
            p = self.world.pose(robot)
            key = self.keys.pose(robot)
            pose = m.Pose2(x_m=p.x_m, y_m=p.y_m, theta_rad=p.theta_rad)
            self.pub.put(
                key, m.RobotPose(header=self.pub.header(key, tick, stamp), robot=robot, pose=pose)
            )
        self._publish_watcher_sensors(tick, stamp)
        for robot in PUSHERS:
            b = self.world.box_sensing(robot)
            key = self.keys.box_sensing(robot)
            self.pub.put(
                key,
                m.BoxSensing(
                    header=self.pub.header(key, tick, stamp),
                    robot=robot,
                    angle_min_rad=b.angle_min_rad,
                    angle_increment_rad=b.angle_increment_rad,
                    range_max_m=b.range_max_m,
                    ranges_m=list(b.ranges_m),
                    in_contact=b.in_contact,
                ),
            )
        key = self.keys.clock
        self.pub.put(
            key,
            m.ClockTick(
                header=self.pub.header(key, tick, stamp),
                sim_time_ns=stamp,
                control_period_ns=self.world.control_period_ns,
                clock=self.opts.clock,
            ),
        )

    def _publish_watcher_sensors(self, tick: int, stamp: int) -> None:
        scan = self.world.lidar(WATCHER)
        key = self.keys.lidar(WATCHER)
        self.pub.put(
            key,
            m.LidarScan(
                header=self.pub.header(key, tick, stamp),
                robot=WATCHER,
                angle_min_rad=scan.angle_min_rad,
                angle_increment_rad=scan.angle_increment_rad,
                range_max_m=scan.range_max_m,
                ranges_m=list(scan.ranges_m),
            ),
        )
        seen = self.world.target(WATCHER)
        key = self.keys.target(WATCHER)
        self.pub.put(
            key,
            m.TargetSighting(
                header=self.pub.header(key, tick, stamp),
                robot=WATCHER,
                visible=seen.visible,
                range_m=seen.range_m,
                bearing_rad=seen.bearing_rad,
            ),
        )

    def _publish_truth(self, tick: int, stamp: int) -> None:
        truth = self.world.truth()
        robots = {r.name: r for r in truth.robots}
        left, right = robots[PUSHERS[0]].pose, robots[PUSHERS[1]].pose
        self.deviation.update(
            (truth.box.x_m, truth.box.y_m), (left.x_m, left.y_m), (right.x_m, right.y_m)
        )
        key = self.keys.truth
        self.pub.put(
            key,
            m.GroundTruth(
                header=self.pub.header(key, tick, stamp),
                sim_time_ns=stamp,
                box=_pose(truth.box),
                truck=_pose(truth.truck),
                robots=[
                    m.RobotTruth(name=r.name, pose=_pose(r.pose), box_contact=r.box_contact)
                    for r in truth.robots
                ],
                deviation_m=self.deviation.current_m,
                distance_to_goal_m=self.world.distance_to_goal_m(),
            ),
        )

    async def wait_for_commands(self, tick: int) -> None:
        """Until every live, responsive agent has answered ``tick``.

        An agent that misses the deadline is not waited for again until it answers a tick on
        time (its robot is stopped meanwhile): one hung agent costs one deadline, not one per
        tick for the rest of the run.
        """
        for robot in [r for r in self.unresponsive if self.commands.answered(r, tick)]:
            self.unresponsive.discard(robot)
            self.event("agent_responsive", f"{robot} answers again at tick {tick}")
        pending = self._pending(tick)
        if not pending:
            return
        # One timer for the tick, not one per wake-up: the deadline only sets the same event
        # (see __init__) that a command or a token change sets, and is checked on each wake.
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.opts.lockstep_deadline_s
        timer = loop.call_at(deadline, self.wake.set)
        try:
            while pending:
                if loop.time() >= deadline:
                    self.deterministic = False
                    self.unresponsive.update(pending)
                    self.event(
                        "lockstep_deadline", f"tick {tick}: no command from {', '.join(pending)}"
                    )
                    return
                self.wake.clear()
                await self.wake.wait()
                pending = self._pending(tick)
        finally:
            timer.cancel()

    def _pending(self, tick: int) -> list[str]:
        """The live, responsive agents that still owe a command for ``tick``."""
        return [
            r
            for r in ROBOTS
            if r in self.liveness.alive
            and r not in self.unresponsive
            and not self.commands.answered(r, tick)
            and not self._command_withheld(r, tick)
        ]

    def _command_withheld(self, robot: str, tick: int) -> bool:
        """A fault dropped or held this command: settled, the robot stops for the tick."""
        faults = self.bus.faults
        return faults is not None and faults.withheld(self.keys.command(robot), tick)

    def apply_commands(self, tick: int) -> None:
        period_ticks = max(1, round(COMMAND_TIMEOUT_S * 1e9 / self.world.control_period_ns))
        for robot in ROBOTS:
            cmd = self.commands.latest.get(robot)
            fresh = cmd is not None and (
                cmd.header.tick == tick
                if self.opts.clock == "lockstep"
                else tick - cmd.header.tick <= period_ticks
            )
            if robot not in self.liveness.alive or cmd is None or not fresh:
                self.world.stop(robot)
            else:
                self.world.set_wheels(robot, cmd.phi_l_radps, cmd.phi_r_radps)

    def report_losses(self) -> None:
        while self.liveness.lost:
            name = self.liveness.lost.pop(0)
            self.agents_lost.append(name)
            self.event("process_lost", f"{name} lost its liveliness token")

    def report_collisions(self) -> None:
        while self.collisions_reported < self.world.obstacle_collisions:
            self.collisions_reported += 1
            self.event("collision", f"obstacle contact #{self.collisions_reported}")

    async def run(self) -> m.RunSummary:
        sc = self.opts.scenario
        max_ticks = int(sc.sim.max_time_s * sc.sim.control_hz)
        self.publish_world()
        self.event(
            "run_started", f"scenario {sc.name}, seed {self.opts.seed}, clock {self.opts.clock}"
        )
        start_wall = time.monotonic()
        reason = "time limit reached"
        success = False
        while True:
            tick = self.world.tick
            self.commands.current_tick = tick
            if self.nemesis is not None:  # before the tick: who is there to see it is settled
                await self.nemesis.at(self.stamp_ns / 1e9, tick)
                self.report_losses()
            self.publish_sensors()
            if self.world.goal_reached():
                success, reason = True, "box delivered to the truck"
                break
            if tick >= max_ticks:
                break
            if not (set(ROBOTS) & self.liveness.alive):
                reason = "every agent is gone"
                break
            if self.bus.faults is not None:
                self.bus.faults.advance(tick)  # commands held until this tick arrive now
            if self.opts.clock == "lockstep":
                await self.wait_for_commands(tick)
            else:
                target = (
                    start_wall + (tick + 1) * self.world.control_period_ns / 1e9 / self.opts.rate
                )
                await asyncio.sleep(max(0.0, target - time.monotonic()))
            self.report_losses()
            self.apply_commands(tick)
            self.world.advance()
            self.report_collisions()
        return self.summary(success, reason)

    def summary(self, success: bool, reason: str) -> m.RunSummary:
        key = self.keys.summary
        return m.RunSummary(
            header=self.pub.header(key, self.world.tick, self.stamp_ns),
            success=success,
            reason=reason,
            scenario=self.opts.scenario.name,
            sim_time_s=self.stamp_ns / 1e9,
            final_distance_m=self.world.distance_to_goal_m(),
            mean_deviation_m=self.deviation.mean_m,
            max_deviation_m=self.deviation.max_m,
            obstacle_collisions=self.world.obstacle_collisions,
            wheel_limit_violations=self.world.wheel_limit_violations,
            ticks=self.world.tick,
            seed=self.opts.seed,
            clock=self.opts.clock,
            deterministic=self.deterministic,
            rejected_messages=self.commands.rejected,
        )


def _pose(p: object) -> m.Pose2:
    return m.Pose2(x_m=p.x_m, y_m=p.y_m, theta_rad=p.theta_rad)  # type: ignore[attr-defined]


async def serve(args: argparse.Namespace, opts: Options) -> None:
    loop = asyncio.get_running_loop()
    with open_bus(process.bus_config(args), loop) as bus:
        sim = Simulator(bus, opts)
        process.install_faults(bus, args, SIMULATOR, opts.keys)
        if bus.faults is not None:
            bus.faults.on_withheld(sim.commands.arrived.set)
        sim.wire()
        await sim.wait_for_team()
        try:
            summary = await sim.run()
        except ProcessFaultError as err:
            raise process.Failed(str(err)) from None
        sim.event("run_finished", summary.reason)
        sim.pub.put(opts.keys.summary, summary)
        await asyncio.sleep(SUMMARY_LINGER_S)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario name or TOML file")
    process.add_bus_options(parser)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument(
        "--rate", type=float, default=1.0, help="realtime: sim seconds per wall second"
    )
    parser.add_argument(
        "--wait-for",
        action="append",
        default=[],
        metavar="PROCESS",
        help="also wait for this process's liveliness before tick 0 (e.g. recorder)",
    )


def main(args: argparse.Namespace) -> int:
    try:
        scenario = load(args.scenario)
    except ScenarioError as err:
        print(f"pushwatch sim: {err}", file=__import__("sys").stderr)
        return 2
    timeline = None
    if args.faults:
        from pushwatch.faults.plan import FaultPlanError
        from pushwatch.faults.plan import load as load_plan

        try:
            plan = load_plan(args.faults)
        except FaultPlanError as err:
            print(f"pushwatch sim: {err}", file=__import__("sys").stderr)
            return 2
        timeline = ProcessTimeline(plan) if plan.process_rules else None
    opts = Options(
        scenario=scenario,
        keys=RunKeys(args.run_id),
        seed=args.seed,
        clock=args.clock,
        rate=args.rate,
        wait_for=tuple(args.wait_for),
        process_faults=timeline,
    )
    return process.run(lambda: serve(args, opts), args.parent_pid)
