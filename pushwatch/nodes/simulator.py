"""The simulator process: integrates the world and is the clock of the run.

Per control tick k it publishes every robot's own pose and sensor readings, the clock tick and
then the ground truth; it then waits for the wheel commands of tick k (lockstep) or for the wall
clock (realtime), applies them and advances the physics by one control period.

This module is the shell: wiring, the tick loop and the verdict. When a tick may advance and
which command drives a robot is the clock policy (sim_clock.py: lockstep waits for every live
agent, realtime for the wall clock); what goes on the bus each tick is sim_publish.py.

Nothing that no receiver would accept is published (``codec.encode`` validates): when the
physics diverges (a pose no longer finite, ``World.divergence``) the run ends there, with a
verdict saying so, before the tick's messages are built.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import sys
import time
from dataclasses import dataclass
from typing import Literal

from agents.strategy.degraded import team_stopped_for_good
from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.files import ConfigError
from bus_schemas.keys import SIMULATOR, RunKeys
from bus_schemas.roles import WATCHER_ROLE, pusher_role
from bus_schemas.scenario import Push, Scenario, load
from bus_schemas.team import robot_ids
from pushwatch.bus import process
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.ticks import TickInputs
from pushwatch.bus.zenoh_bus import Bus
from pushwatch.faults.schedule import ProcessTimeline
from pushwatch.nodes.process_faults import ProcessFaultError, ProcessFaults
from pushwatch.nodes.sim_clock import (
    LOCKSTEP_DEADLINE_S,
    UNSEEN_LIMIT_S,
    Commands,
    Liveness,
    LockstepClock,
    RealtimeClock,
)
from pushwatch.nodes.sim_publish import SimPublisher
from pushwatch.nodes.sim_roles import RoleBook
from pushwatch.nodes.sim_stops import StopBook
from sim.disturbances import SCENARIO_SOURCE
from sim.world import World

Clock = Literal["lockstep", "realtime"]

STARTUP_TIMEOUT_S = 60.0
RUN_OVER = "run_over"  # the end notice to each agent (run_finished is the run's own event)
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
    unseen_limit_s: float = UNSEEN_LIMIT_S  # no agent in sight this long ends the run
    pushes: tuple[tuple[str, Push], ...] = ()  # the plan's push rules: (rule name, push)


class Simulator:
    def __init__(self, bus: Bus, opts: Options) -> None:
        self.bus = bus
        self.opts = opts
        self.keys = opts.keys
        self.robots = robot_ids(opts.scenario.team)  # one agent per robot, in the team's order
        self.world = World(opts.scenario, opts.seed, opts.pushes)
        self.pub = Outbox(bus, SIMULATOR)
        disturbed = opts.scenario.disturbed or bool(opts.pushes)
        self.publish = SimPublisher(
            self.pub, self.keys, self.world, opts.scenario, disturbed=disturbed
        )
        self.inputs = TickInputs(bus)
        # A command arriving and a liveliness change wake the same waiter (the lockstep clock).
        wake = asyncio.Event()
        self.commands = Commands(robots=self.robots, arrived=wake)
        self.liveness = Liveness(robots=self.robots, changed=wake)
        self.clock: LockstepClock | RealtimeClock
        if opts.clock == "lockstep":
            self.clock = LockstepClock(
                self.commands, self.liveness, self.inputs, self.keys, self.event, wake,
                opts.lockstep_deadline_s, reask=self.publish.reask,
                unseen_limit_s=opts.unseen_limit_s, control_period_ns=self.world.control_period_ns,
            )  # fmt: skip
        else:
            self.clock = RealtimeClock(self.world.control_period_ns, opts.rate)
        self.roles = RoleBook.of_team(opts.scenario.team)
        self.stops = StopBook()
        self.collisions_reported = 0
        self.agents_lost: list[str] = []
        self.gave_up: str | None = None  # the run ended on --unseen-limit-s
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
                ended=self.liveness.ended,
                returned=self.liveness.returned,
                team=self.robots,
            )

    # ---- bus wiring
    def wire(self) -> None:
        for robot in self.robots:
            self.bus.subscribe(self.keys.command(robot), self.commands.on_message)
        self.bus.watch_alive(self.keys.all_alive, self.liveness.on_change)
        self.roles.wire(self.bus.subscribe, self.keys, self.robots)
        self.stops.wire(self.bus.subscribe, self.keys, self.robots)
        if self.nemesis is not None:
            self.nemesis.wire()
        self.bus.declare_alive(self.keys.alive(SIMULATOR))

    async def wait_for_team(self) -> None:
        """Until every agent (and whatever --wait-for names) holds its liveliness token.

        The subscription reports tokens as they come; a query every second as well, because a
        token declared while the subscription's history was being fetched could be missed.
        """
        needed = set(self.robots) | set(self.opts.wait_for)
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

    @property
    def deterministic(self) -> bool:
        return self.clock.deterministic

    def event(self, kind: str, detail: str) -> None:
        self.pub.event(self.keys.events(SIMULATOR), self.world.tick, self.stamp_ns, kind, detail)

    def announce_end(self) -> None:
        """The run is over, to each agent on a key of its own (``sim/<robot>/end``): an agent
        ends on it, or on the verdict, never on the simulator's token out of sight (a link may
        only be down). Where the ACL keeps ``truth/**`` from the agents this is all they get."""
        for robot in self.robots:
            key = self.keys.end(robot)
            self.pub.event(key, self.world.tick, self.stamp_ns, RUN_OVER, "the run is over")

    def process_fault_event(self, kind: str, detail: str) -> None:
        """A kill/restart/freeze/resume step, on faults/sim like every injected fault."""
        self.pub.event(self.keys.faults(SIMULATOR), self.world.tick, self.stamp_ns, kind, detail)

    def report_pushes(self) -> None:
        """Each push beginning at this tick as an event: a fault plan's on faults/sim like every
        injected fault, the scenario's own on events/sim."""
        for push in self.publish.pushes_now:
            detail = (
                f"{push.source}: push on the box, impulse ({push.impulse_x_ns:.4g}, "
                f"{push.impulse_y_ns:.4g}) N·s over {push.duration_s:g} s at "
                f"({push.x_m:.3f}, {push.y_m:.3f})"
            )
            if push.source == SCENARIO_SOURCE:
                self.event("push", detail)
            else:
                self.process_fault_event("fault_push", detail)

    def apply_commands(self, tick: int) -> None:
        """Each robot's command that drives this tick (the clock says which), else stop.

        An agent out of sight (its link may be down) is no different: its newest command drives
        until it is older than the drivers' timeout (sim/drivers.py), in either clock.
        """
        for robot in self.robots:
            cmd = self.commands.latest.get(robot)
            if robot in self.liveness.ended or cmd is None or not self.clock.drives(cmd, tick):
                self.world.stop(robot)
            else:
                self.world.set_wheels(robot, cmd.phi_l_radps, cmd.phi_r_radps)

    def carry_off_replaced(self, tick: int) -> None:
        """The roles' holders as said up to ``tick`` (sim_roles.py): the formation's figures
        follow them, and a robot that ended for good and whose role went to another is taken
        out of the world, with an event."""
        for role, robot, before in self.roles.due(tick):
            if before is None:
                continue
            self.publish.replaced(before, robot)  # the formation's figures follow the holder
            if before in self.liveness.ended and self.world.carry_off(before):
                self.event(
                    "robot_carried_off",
                    f"{before}: lost for good, its role {role} went to {robot}; its body is "
                    "taken out of the world (a simplification: carried off)",
                )

    def cannot_push(self, tick: int) -> str | None:
        """A pusher role lost for good with no spare to take it (sim_roles.py): why the run
        ends here, announced as an event; None: the team can still move the box."""
        sc = self.opts.scenario
        grace = max(1, round(sc.roles.grace_s * sc.sim.control_hz))
        why = self.roles.cannot_push(tick, sc.team, sc.roles.pushers, grace, self.liveness.ended)
        if why is not None:
            self.event("team_cannot_push", why)
        return why

    def stopped_for_good(self, tick: int) -> str | None:
        """Every pusher stalled for good by the progress watchdog, or the watcher lost for
        good, no spare left, and every pusher stopped for good (sim_stops.py): why the run
        ends here, announced as an event; None: it goes on."""
        sc = self.opts.scenario
        pushers = (pusher_role(i) for i in range(1, sc.roles.pushers + 1))
        holders = {role: self.roles.holder(role) for role in pushers}
        said = self.stops.said_up_to(tick)
        stall = team_stopped_for_good(holders, said, stalled=True)
        if stall is not None:
            why = f"the formation stalled for good: {stall}"
            self.event("team_stopped", why)
            return why
        grace = max(1, round(sc.roles.grace_s * sc.sim.control_hz))
        ended = self.liveness.ended
        watcher = self.roles.lost_for_good(WATCHER_ROLE, tick, sc.team, grace, ended)
        if watcher is None:
            return None
        stop = team_stopped_for_good(holders, said)
        if stop is None:
            return None
        why = f"the pushers stopped for good ({watcher} lost for good): {stop}"
        self.event("team_stopped", why)
        return why

    def report_losses(self) -> None:
        """Tokens lost and back, as events (the order they went and came in)."""
        while self.liveness.lost:
            name = self.liveness.lost.pop(0)
            self.agents_lost.append(name)
            self.event("process_lost", f"{name} lost its liveliness token")
        while self.liveness.back:
            name = self.liveness.back.pop(0)
            self.event("process_back", f"{name} is back in sight")

    def over(self) -> str | None:
        """Why the run ends without a verdict on the box, if it does: every agent ended (the
        fault plan killed them), or none in sight for ``unseen_limit_s``."""
        if self.liveness.all_ended():
            return "every agent is gone"
        if self.liveness.out_of_sight_s() >= self.opts.unseen_limit_s:
            self.gave_up = f"no agent in sight for {self.opts.unseen_limit_s:g} s"
            return self.gave_up
        return None

    def report_collisions(self) -> None:
        while self.collisions_reported < self.world.obstacle_collisions:
            self.collisions_reported += 1
            self.event("collision", f"obstacle contact #{self.collisions_reported}")

    async def run(self) -> m.RunSummary:
        sc = self.opts.scenario
        max_ticks = int(sc.sim.max_time_s * sc.sim.control_hz)
        self.publish.world_description()
        self.event(
            "run_started", f"scenario {sc.name}, seed {self.opts.seed}, clock {self.opts.clock}"
        )
        if isinstance(self.clock, RealtimeClock):
            self.clock.start()
        self.liveness.unplanned_losses = 0  # a token lost before tick 0 did not shape the run
        reason = "time limit reached"
        success = False
        while True:
            tick = self.world.tick
            self.commands.current_tick = tick
            diverged = self.world.divergence()
            if diverged is not None:  # NaN is never published: the run ends with a verdict
                reason = f"physics diverged at tick {tick}: {diverged}"
                break
            if self.nemesis is not None:  # before the tick: who is there to see it is settled
                await self.nemesis.at(self.stamp_ns / 1e9, tick)
                self.report_losses()
            try:
                self.publish.tick(self.opts.clock)
            except codec.EncodeError as err:  # anything else no receiver would accept
                reason = f"tick {tick} could not be published: {err}"
                break
            self.report_pushes()
            if self.world.goal_reached():
                success, reason = True, "box delivered to the truck"
                break
            if tick >= max_ticks:
                break
            if (why := self.over()) is not None:
                reason = why
                break
            self.inputs.begin(tick)  # commands held until this tick arrive now
            await self.clock.wait(tick)
            self.report_losses()
            if (why := self.over()) is not None:
                reason = why
                break
            self.carry_off_replaced(tick)
            if (why := self.cannot_push(tick) or self.stopped_for_good(tick)) is not None:
                reason = why
                break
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
            final_distance_m=self.publish.distance_to_goal_m,  # as last published: finite
            mean_deviation_m=self.publish.deviation.mean_m,
            max_deviation_m=self.publish.deviation.max_m,
            obstacle_collisions=self.world.obstacle_collisions,
            wheel_limit_violations=self.world.wheel_limit_violations,
            ticks=self.world.tick,
            seed=self.opts.seed,
            clock=self.opts.clock,
            deterministic=self.deterministic,
            rejected_messages=self.commands.rejected,
            min_clearance_m=self.publish.min_clearance_m,
            max_drive_without_box_m=self.publish.without_box.max_m,
        )


async def serve(
    args: argparse.Namespace, opts: Options, opener: process.BusOpener = process.own_bus
) -> None:
    loop = asyncio.get_running_loop()
    with opener(args, loop) as bus:
        sim = Simulator(bus, opts)
        process.install_faults(
            bus, args, SIMULATOR, opts.keys, on_withheld=sim.commands.arrived.set,
            team=sim.robots,
        )  # fmt: skip
        link = process.LinkNotice(SIMULATOR)
        bus.watch_link(link)
        sim.wire()
        await sim.wait_for_team()
        try:
            summary = await sim.run()
        except ProcessFaultError as err:
            raise process.Failed(str(err)) from None
        link.quiet = True
        process.flush_faults(bus)
        sim.event("run_finished", summary.reason)
        sim.pub.put(opts.keys.summary, summary)
        sim.announce_end()
        await bus.settle(SUMMARY_LINGER_S)
        if sim.gave_up is not None:  # a verdict was sent (for whoever hears it), but: exit 1
            raise process.Failed(f"{SIMULATOR}: {sim.gave_up}")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario name or TOML file")
    process.add_bus_options(parser)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument(
        "--rate", type=float, default=1.0, help="realtime: sim seconds per wall second"
    )
    parser.add_argument(
        "--unseen-limit-s",
        type=process.positive_seconds,
        default=UNSEEN_LIMIT_S,
        metavar="S",
        help="end the run when no agent has been in sight this long: the links are down or "
        f"everyone is gone (default {UNSEEN_LIMIT_S:g}); one agent out of sight is waited for",
    )
    parser.add_argument(
        "--wait-for",
        action="append",
        default=[],
        metavar="PROCESS",
        help="also wait for this process's liveliness before tick 0 (e.g. recorder)",
    )


def body(args: argparse.Namespace, opener: process.BusOpener = process.own_bus) -> process.Body:
    """The simulator's life for these arguments; ConfigError (one line) if they are unusable."""
    scenario = load(args.scenario)
    timeline = None
    pushes: tuple[tuple[str, Push], ...] = ()
    if args.faults:
        from pushwatch.faults.plan import load as load_plan
        from pushwatch.faults.plan import plan_pushes_checked

        plan = load_plan(args.faults)
        timeline = ProcessTimeline(plan) if plan.process_rules else None
        pushes = plan_pushes_checked(plan, scenario, args.faults)
    opts = Options(
        scenario=scenario,
        keys=RunKeys(args.run_id),
        seed=args.seed,
        clock=args.clock,
        rate=args.rate,
        wait_for=tuple(args.wait_for),
        process_faults=timeline,
        unseen_limit_s=args.unseen_limit_s,
        pushes=pushes,
    )
    return lambda: serve(args, opts, opener)


def main(args: argparse.Namespace) -> int:
    try:
        life = body(args)
    except ConfigError as err:
        print(f"pushwatch sim: {err}", file=sys.stderr)
        return 2
    return process.run(life, args.parent_pid)
