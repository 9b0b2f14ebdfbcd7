"""The simulator process: integrates the world and is the clock of the run.

Per control tick k it publishes every robot's own pose and sensor readings, the clock tick and
then the ground truth; it then waits for the wheel commands of tick k (lockstep) or for the wall
clock (realtime), applies them and advances the physics by one control period.

A world of several teams (a scenario's ``[[teams]]``) is served team by team, each on its own
keys (sim_lanes.py): the run is delivered when every team's box has reached its truck; a team
that delivered first has its robots held still (wheels 0) until the others are done.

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

import msgspec

from agents.strategy.degraded import team_stopped_for_good
from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.files import ConfigError
from bus_schemas.keys import SIMULATOR, RunKeys
from bus_schemas.roles import WATCHER_ROLE, pusher_role
from bus_schemas.scenario import Push, Scenario, load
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
from pushwatch.nodes.sim_lanes import CommandKeys, Lane, lanes_of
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
        self.world = World(opts.scenario, opts.seed, opts.pushes)
        self.pub = Outbox(bus, SIMULATOR)
        disturbed = opts.scenario.disturbed or bool(opts.pushes)
        self.lanes = lanes_of(opts.scenario, self.keys, self.world, self.pub, disturbed=disturbed)
        self.several = len(self.lanes) > 1
        # one agent per robot, in the team's order (team after team)
        self.robots = tuple(robot for lane in self.lanes for robot in lane.robots)
        self.publish = self.lanes[0].publish  # the one team's (pushes, the summary's figures)
        self.inputs = TickInputs(bus)
        # A command arriving and a liveliness change wake the same waiter (the lockstep clock).
        wake = asyncio.Event()
        self.commands = Commands(robots=self.robots, arrived=wake)
        self.liveness = Liveness(robots=self.robots, changed=wake)
        self.clock: LockstepClock | RealtimeClock
        if opts.clock == "lockstep":
            self.clock = LockstepClock(
                self.commands, self.liveness, self.inputs, CommandKeys(self.lanes), self.event,
                wake,
                opts.lockstep_deadline_s, reask=self.publish.reask,
                unseen_limit_s=opts.unseen_limit_s, control_period_ns=self.world.control_period_ns,
            )  # fmt: skip
        else:
            self.clock = RealtimeClock(self.world.control_period_ns, opts.rate)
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
        for lane in self.lanes:
            for robot in lane.robots:
                self.bus.subscribe(lane.keys.command(robot), self.commands.on_message)
        for keys in self.alive_keys:
            self.bus.watch_alive(keys.all_alive, self.liveness.on_change)
        for lane in self.lanes:
            lane.roles.wire(self.bus.subscribe, lane.keys, lane.robots)
            lane.stops.wire(self.bus.subscribe, lane.keys, lane.robots)
        if self.nemesis is not None:
            self.nemesis.wire()
        for keys in self.alive_keys:
            self.bus.declare_alive(keys.alive(SIMULATOR))

    @property
    def alive_keys(self) -> list[RunKeys]:
        """Where tokens are: the run's (recorder, view, launcher) and, with several teams, each
        team's (its agents, and the simulator's own that they watch)."""
        return [self.keys, *(lane.keys for lane in self.lanes if lane.name)]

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
                for keys in self.alive_keys:
                    for key in await self.bus.query_alive(keys.all_alive):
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
        for lane in self.lanes:
            for robot in lane.robots:
                key = lane.keys.end(robot)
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
        held = {r for lane in self.lanes if lane.delivered_tick is not None for r in lane.robots}
        for robot in self.robots:
            cmd = self.commands.latest.get(robot)
            # held: its team delivered, so its robots stand still until the run ends
            drives = cmd is not None and robot not in held and self.clock.drives(cmd, tick)
            if robot in self.liveness.ended or cmd is None or not drives:
                self.world.stop(robot)
            else:
                self.world.set_wheels(robot, cmd.phi_l_radps, cmd.phi_r_radps)

    def carry_off_replaced(self, tick: int) -> None:
        for lane in self.lanes:
            self._carry_off_replaced(lane, tick)

    def _carry_off_replaced(self, lane: Lane, tick: int) -> None:
        """The roles' holders as said up to ``tick`` (sim_roles.py): the formation's figures
        follow them, and a robot that ended for good and whose role went to another is taken
        out of the world, with an event."""
        for role, robot, before in lane.roles.due(tick):
            if before is None:
                continue
            lane.publish.replaced(before, robot)  # the formation's figures follow the holder
            if before in self.liveness.ended and self.world.carry_off(before):
                self.event(
                    "robot_carried_off",
                    f"{before}: lost for good, its role {role} went to {robot}; its body is "
                    "taken out of the world (a simplification: carried off)",
                )

    def cannot_push(self, tick: int) -> str | None:
        """A pusher role of a team lost for good with no spare to take it (sim_roles.py): why
        the run ends here, announced as an event; None: every team can still move its box."""
        for lane in self.lanes:
            if lane.delivered_tick is not None:
                continue  # delivered: a pusher lost now costs it nothing
            sc = lane.scenario
            grace = max(1, round(sc.roles.grace_s * sc.sim.control_hz))
            ended = self.liveness.ended
            why = lane.roles.cannot_push(tick, sc.team, sc.roles.pushers, grace, ended)
            if why is not None:
                why = lane.label + why
                self.event("team_cannot_push", why)
                return why
        return None

    def stopped_for_good(self, tick: int) -> str | None:
        for lane in self.lanes:
            if lane.delivered_tick is not None:
                continue  # its work is done: held still, whatever its pushers now say
            why = self._stopped_for_good(lane, tick)
            if why is not None:
                return why
        return None

    def _stopped_for_good(self, lane: Lane, tick: int) -> str | None:
        """Every pusher of the team stalled for good by the progress watchdog, or the watcher
        lost for good, no spare left, and every pusher stopped for good (sim_stops.py): why
        the run ends here, announced as an event; None: it goes on."""
        sc = lane.scenario
        pushers = (pusher_role(i) for i in range(1, sc.roles.pushers + 1))
        holders = {role: lane.roles.holder(role) for role in pushers}
        said = lane.stops.said_up_to(tick)
        stall = team_stopped_for_good(holders, said, stalled=True)
        if stall is not None:
            why = f"{lane.label}the formation stalled for good: {stall}"
            self.event("team_stopped", why)
            return why
        grace = max(1, round(sc.roles.grace_s * sc.sim.control_hz))
        ended = self.liveness.ended
        watcher = lane.roles.lost_for_good(WATCHER_ROLE, tick, sc.team, grace, ended)
        if watcher is None:
            return None
        stop = team_stopped_for_good(holders, said)
        if stop is None:
            return None
        why = f"{lane.label}the pushers stopped for good ({watcher} lost for good): {stop}"
        self.event("team_stopped", why)
        return why

    def delivered(self, tick: int) -> bool:
        """Whether every team's box has reached its truck (each team's, when it did, an event
        with several teams)."""
        for lane in self.lanes:
            if lane.delivered_tick is None and self.world.goal_reached(lane.name):
                lane.delivered_tick = tick
                lane.publish.delivered = True  # its figures stand as at delivery
                if self.several:
                    self.event("team_delivered", f"{lane.label}box delivered to its truck")
        return all(lane.delivered_tick is not None for lane in self.lanes)

    def publish_tick(self) -> None:
        """Every team's tick on its keys; with several teams then the world's clock on the
        run's (the recorder's and the launcher's time)."""
        for lane in self.lanes:
            lane.publish.tick(self.opts.clock)
        if self.several:
            self.publish.clock_on(self.keys.clock)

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
        for lane in self.lanes:
            lane.publish.world_description()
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
                self.publish_tick()
            except codec.EncodeError as err:  # anything else no receiver would accept
                reason = f"tick {tick} could not be published: {err}"
                break
            self.report_pushes()
            if self.delivered(tick):
                success = True
                reason = (
                    "every team's box delivered" if self.several else "box delivered to the truck"
                )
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
        """The run's verdict. With several teams: every team's figures taken together (the
        worst: the largest distance and deviations, the smallest clearance; every contact and
        violation of the world, a contact between two teams once); each team's own is
        :meth:`team_summaries`."""
        key = self.keys.summary
        lanes = [lane.publish for lane in self.lanes]
        clearances = [c for c in (p.min_clearance_m for p in lanes) if c is not None]
        return m.RunSummary(
            header=self.pub.header(key, self.world.tick, self.stamp_ns),
            success=success,
            reason=reason,
            scenario=self.opts.scenario.name,
            sim_time_s=self.stamp_ns / 1e9,
            final_distance_m=max(p.distance_to_goal_m for p in lanes),  # as last published
            mean_deviation_m=max(p.deviation.mean_m for p in lanes),
            max_deviation_m=max(p.deviation.max_m for p in lanes),
            obstacle_collisions=self.world.collisions,  # one team: its obstacle contacts
            wheel_limit_violations=self.world.wheel_limit_violations,
            ticks=self.world.tick,
            seed=self.opts.seed,
            clock=self.opts.clock,
            deterministic=self.deterministic,
            rejected_messages=self.commands.rejected,
            min_clearance_m=min(clearances) if clearances else None,
            max_drive_without_box_m=max(p.without_box.max_m for p in lanes),
        )

    def team_summaries(self, run: m.RunSummary) -> list[tuple[str, m.RunSummary]]:
        """Each team's verdict on its own summary key (with several teams; none for one):
        delivered or not, when (its box's delivery, else the run's end), its figures."""
        if not self.several:
            return []
        out = []
        period_ns = self.world.control_period_ns
        for lane in self.lanes:
            key, p, done = lane.keys.summary, lane.publish, lane.delivered_tick
            end = done if done is not None else self.world.tick  # its run ends at delivery
            reason = "box delivered to the truck" if done is not None else run.reason
            out.append(
                (
                    key,
                    msgspec.structs.replace(
                        run,
                        header=self.pub.header(key, self.world.tick, self.stamp_ns),
                        success=done is not None,
                        reason=reason,
                        sim_time_s=end * period_ns / 1e9,
                        ticks=end,
                        final_distance_m=p.distance_to_goal_m,
                        mean_deviation_m=p.deviation.mean_m,
                        max_deviation_m=p.deviation.max_m,
                        obstacle_collisions=self.world.team_collisions(lane.name),
                        wheel_limit_violations=self.world.team_wheel_limit_violations(lane.name),
                        min_clearance_m=p.min_clearance_m,
                        max_drive_without_box_m=p.without_box.max_m,
                    ),
                )
            )
        return out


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
        for key, team_summary in sim.team_summaries(summary):
            sim.pub.put(key, team_summary)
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
    if args.faults and scenario.teams:
        raise ConfigError(f"{args.faults}: fault plans with several teams are not built yet")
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
