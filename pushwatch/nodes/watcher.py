"""The watcher shell: the agent of the robot that holds the watcher role (``pushwatch agent
<id>``, ``watcher`` in a table-form scenario). It maps obstacles with its lidar, sees the truck,
shares both, drives itself.

Per tick k, once its own pose, scan, sighting and the clock of tick k are in, it updates its map,
publishes the shared perception of tick k, and its wheel command of tick k.
"""

from __future__ import annotations

import argparse
import asyncio
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from agents import strategy as core
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from bus_schemas.roles import SPARE, WATCHER_ROLE
from bus_schemas.scenario import AgentView
from pushwatch.bus import process
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.ticks import Readiness, TickBuffer, TickInputs, readiness
from pushwatch.bus.zenoh_bus import Bus
from pushwatch.nodes.agent_shell import (
    UNSEEN_LIMIT_S,
    Crew,
    Inbound,
    Membership,
    OneAtATime,
    RunControl,
    add_arguments,
    live,
    publish_stop,
    track_peer,
)
from pushwatch.nodes.role_seat import RoleSeat

__all__ = ["Watcher", "add_arguments", "body"]

M = TypeVar("M", bound=m.Message)

# The destination sent while destination_valid is false (the field is not optional).
NO_DESTINATION = m.Point(x_m=0.0, y_m=0.0)


@dataclass
class Watcher:
    bus: Bus
    keys: RunKeys
    view: AgentView
    crew: Crew  # its robot is crew.me; the pushers are crew.pushers
    first_tick: int | None = None  # --first-tick: a restarted watcher joins the run there
    unseen_limit_s: float = UNSEEN_LIMIT_S  # --unseen-limit-s: see RunControl
    gone_at_start: tuple[str, ...] = ()  # --gone: peers down as it (re)starts

    decides_from_previous_tick = False  # see agent_shell.AgentNode

    def __post_init__(self) -> None:
        self.name = name = self.crew.me.id
        self.pushers = frozenset(self.crew.pushers)
        self.out = Outbox(self.bus, name)
        self.inbound = Inbound()
        self.control = RunControl(unseen_limit_s=self.unseen_limit_s)
        k, inputs = self.keys, TickInputs(self.bus)
        self.inputs = inputs
        self.poses: TickBuffer[m.RobotPose] = inputs.buffer(k.pose(name))
        self.scans: TickBuffer[m.LidarScan] = inputs.buffer(k.lidar(name))
        self.sightings: TickBuffer[m.TargetSighting] = inputs.buffer(k.target(name))
        self.clocks: TickBuffer[m.ClockTick] = inputs.buffer(k.clock)
        v = self.view
        self.config = core.WatcherConfig(params=v.strategy, robot=v.robot, sensors=v.sensors)
        self.memory = core.initial_watcher_memory(v.strategy)
        self.next_tick = self.first_tick or 0
        self.members = Membership()
        self.members.start_gone(self.gone_at_start)
        self.step_ready = OneAtATime(self._step_ready)
        # Per-tick constants, made once: the keys.
        self.command_key = self.keys.command(name)
        self.state_key = self.keys.state(name)
        self.perception_key = self.keys.perception_of(name)
        # What it says each tick, in the order it says it (the command last): sent again as it
        # was when the simulator asks for a tick again (see _on_clock).
        self.answer_keys = (self.perception_key, self.state_key, self.command_key)
        self.seat = RoleSeat(
            self.bus, k, inputs, self.out, self.inbound, v, self.crew, self.members,
            on_heard=self.step_ready,
        )  # fmt: skip

    def wire(self) -> None:
        k, i, name = self.keys, self.inbound, self.name
        self.bus.subscribe(k.pose(name), i.handler(m.RobotPose, self._store(self.poses)))
        self.bus.subscribe(k.lidar(name), i.handler(m.LidarScan, self._store(self.scans)))
        self.bus.subscribe(k.target(name), i.handler(m.TargetSighting, self._store(self.sightings)))
        self.bus.subscribe(k.clock, i.handler(m.ClockTick, self._on_clock))
        self.bus.watch_alive(k.all_alive, self._on_alive)
        self.seat.wire()
        self.control.wire(self.bus, k, i, name)
        self.bus.declare_alive(k.alive(name))  # last: everything above is ready to receive

    def _on_alive(self, key: str, alive: bool) -> None:
        track_peer(
            self.members, key, alive, out=self.out, keys=self.keys, sender=self.name,
            tick=self.next_tick, control_hz=self.view.sim.control_hz,
            run_over=self.control.finished.is_set(), robots=self.crew.robots,
        )  # fmt: skip
        self.step_ready()

    def _on_clock(self, clock: m.ClockTick) -> None:
        """A clock tick; one of a tick already answered, numbered anew, is the simulator asking
        again (a link was cut, the answer may be lost): the same answer again, as it was."""
        tick = clock.header.tick
        known = self.clocks.get(tick)
        self.clocks.put(tick, clock)
        if known is not None and known.header.seq != clock.header.seq and tick < self.next_tick:
            self.out.resend(self.seat.said_keys + self.answer_keys)
        self.step_ready()

    def _store(self, buffer: TickBuffer[M]) -> Callable[[M], None]:
        def put(msg: M) -> None:
            buffer.put(msg.header.tick, msg)
            self.step_ready()

        return put

    def _step_ready(self) -> None:
        # Realtime: if we fell behind, act on the newest complete tick and skip the rest.
        newest = self.clocks.latest()
        if newest and newest.clock == "realtime" and newest.header.tick > self.next_tick:
            self.next_tick = newest.header.tick
        while True:
            self.next_tick = self.members.next_tick(self.next_tick, self.clocks.latest_tick)
            tick = self.next_tick
            if not self.clocks.has(tick) and not self.inputs.settles_unarrived:
                return  # nothing settles a tick before its clock arrives
            self.inputs.begin(tick, self.clocks.latest_tick)
            own = readiness(tick, (self.poses, self.scans, self.sightings, self.clocks))
            if own is Readiness.WAIT:
                return
            self.members.handled(tick)
            if not self.seat.ready(tick, lockstep=self._lockstep()):
                return  # the team's role drafts of tick - 1 first
            self.step(tick, blind=self._blind(tick, own))
            self.next_tick += 1

    def _lockstep(self) -> bool:
        clock = self.clocks.latest()
        return clock is None or clock.clock == "lockstep"

    def _blind(self, tick: int, own: Readiness) -> bool:
        """A fault withheld its scan, sighting or clock of ``tick`` (a withheld pose alone is
        the tick function's to bridge: it dead-reckons)."""
        return own is Readiness.BLIND and not (
            self.scans.has(tick) and self.sightings.has(tick) and self.clocks.has(tick)
        )

    def readings_of(self, tick: int) -> core.WatcherReadings:
        pose, scan, seen, clock = (
            self.poses.get(tick), self.scans.get(tick), self.sightings.get(tick),
            self.clocks.get(tick),
        )  # fmt: skip
        assert scan and seen and clock
        own = None if pose is None else pose.pose
        return core.WatcherReadings(own, scan, seen, clock.control_period_ns / 1e9)

    def step(self, tick: int, *, blind: bool) -> None:
        hz = self.view.sim.control_hz
        pose = self.poses.get(tick)
        if self.seat.decide(tick, None if pose is None else pose.pose) != WATCHER_ROLE:
            self.stand_down(tick)
            return
        readings = None if blind else self.readings_of(tick)
        gone = tuple(sorted(self.members.gone & self.pushers))
        result = core.watcher_tick(self.config, tick, readings, gone, self.memory)
        self.memory = result.memory
        if result.pose is None:  # stop, and still share what it knows: pushers wait for it
            self.publish_perception(tick, tick * (1_000_000_000 // hz), result.perception)
            publish_stop(self.out, self.command_key, self.name, tick, hz)  # last, as below
            return
        clock = self.clocks.get(tick)
        assert clock is not None
        stamp = clock.sim_time_ns
        # One burst, the command last: when the simulator has the command, everything else of
        # the tick has left this process too, so a fault that kills or freezes it between two
        # ticks never loses half a tick (and the encoding is done before the first put).
        with self.out.burst():
            self.publish_perception(tick, stamp, result.perception)
            key = self.state_key
            self.out.put(
                key,
                m.AgentState(
                    header=self.out.header(key, tick, stamp),
                    robot=self.name,
                    pose=result.pose,  # measured, or dead-reckoned over a withheld one
                    pose_tick=self._newest_pose_tick(tick),
                    mode=result.mode,
                    perception_tick=tick,
                ),
            )
            key = self.command_key
            self.out.put(
                key,
                m.WheelCommand(
                    header=self.out.header(key, tick, stamp),
                    robot=self.name,
                    phi_l_radps=result.wheels.phi_l_radps,
                    phi_r_radps=result.wheels.phi_r_radps,
                ),
            )

    def stand_down(self, tick: int) -> None:
        """Not the watcher at ``tick`` (another robot's claim stands, or a restart still
        listening): it shares no perception, says so in its state and stands still."""
        hz = self.view.sim.control_hz
        stamp = tick * (1_000_000_000 // hz)
        found = self.poses.latest_at_or_before(tick)
        me = self.crew.me
        pose = (
            m.Pose2(x_m=me.x_m, y_m=me.y_m, theta_rad=me.theta_rad)
            if found is None
            else (found[1].pose)
        )
        with self.out.burst():
            key = self.state_key
            self.out.put(
                key,
                m.AgentState(
                    header=self.out.header(key, tick, stamp),
                    robot=self.name,
                    pose=pose,
                    pose_tick=0 if found is None else found[0],
                    mode=SPARE,
                    perception_tick=-1,
                    has_pose=found is not None,
                ),
            )
            publish_stop(self.out, self.command_key, self.name, tick, hz)

    def _newest_pose_tick(self, tick: int) -> int:
        """The tick of the newest measured own pose at or before ``tick`` (as a pusher's
        state says it): ``tick`` itself unless that pose was dead-reckoned."""
        found = self.poses.latest_at_or_before(tick)
        return tick if found is None else found[0]

    def publish_perception(self, tick: int, stamp: int, view: core.PerceptionView) -> None:
        dest = view.destination
        key = self.perception_key
        self.out.put(
            key,
            m.Perception(
                header=self.out.header(key, tick, stamp),
                destination_valid=dest is not None,
                destination=NO_DESTINATION if dest is None else dest,
                destination_vx_mps=view.destination_vx_mps,
                destination_vy_mps=view.destination_vy_mps,
                obstacle_points=view.obstacle_points,  # the map's own tuple, as it is
                map_resolution_m=self.view.strategy.map_resolution_m,
            ),
        )


async def serve(
    args: argparse.Namespace, view: AgentView, crew: Crew, opener: process.BusOpener
) -> None:
    loop = asyncio.get_running_loop()
    with opener(args, loop) as bus:
        watcher = Watcher(
            bus, RunKeys(args.run_id), view, crew, first_tick=args.first_tick,
            unseen_limit_s=args.unseen_limit_s, gone_at_start=tuple(args.gone),
        )  # fmt: skip
        await live(watcher, bus, args, crew.me.id)


def body(
    args: argparse.Namespace, view: AgentView, crew: Crew, opener: process.BusOpener
) -> process.Body:
    """The watcher's life for these arguments (the agent's, pushwatch/nodes/agent.py)."""
    return lambda: serve(args, view, crew, opener)
