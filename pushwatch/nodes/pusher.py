"""A pusher process (``pusher_l`` = the paper's q2, ``pusher_r`` = q3).

It never sees obstacles or the destination except through the watcher's shared perception.

Per tick k it first publishes its state (pose of tick k and the mode it is in), then decides.
The formation decision uses a *snapshot of tick k-1*: both pushers' poses of k-1 (its own, kept
here, and the partner's state message of k-1) and the watcher's perception of k-1. Both pushers
so run the same pure function on the same inputs and reach the same mode without negotiating,
and nobody waits for a message published in the same tick: in lockstep, everything a pusher needs
at tick k was published before the simulator released tick k.
"""

from __future__ import annotations

import argparse
import asyncio
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, TypeVar

from agents import strategy as core
from bus_schemas import messages as m
from bus_schemas.keys import PUSHER_LEFT, PUSHER_RIGHT, WATCHER, RunKeys, partner_of
from bus_schemas.scenario import AgentView, ScenarioError, load_agent_view
from pushwatch.bus import process
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.ticks import TickBuffer
from pushwatch.bus.zenoh_bus import Bus, open_bus
from pushwatch.nodes.agent_shell import (
    Inbound,
    Membership,
    OneAtATime,
    RunControl,
    advance_faults,
    inputs_state,
    pose2,
    pose_of,
    publish_stop,
    report_rejections,
    track_peer,
    withheld,
)

M = TypeVar("M", bound=m.Message)
Side = Literal["left", "right"]


@dataclass
class Pusher:
    bus: Bus
    keys: RunKeys
    view: AgentView
    name: str
    first_tick: int | None = None  # --first-tick: a restarted pusher joins the run there

    def __post_init__(self) -> None:
        self.partner = partner_of(self.name)
        self.side: Side = "left" if self.name == PUSHER_LEFT else "right"
        self.out = Outbox(self.bus, self.name)
        self.inbound = Inbound()
        self.control = RunControl()
        self.poses: TickBuffer[m.RobotPose] = TickBuffer()
        self.boxes: TickBuffer[m.BoxSensing] = TickBuffer()
        self.clocks: TickBuffer[m.ClockTick] = TickBuffer()
        self.partner_states: TickBuffer[m.AgentState] = TickBuffer()
        self.perceptions: TickBuffer[m.Perception] = TickBuffer()
        self.members = Membership()
        self.step_ready = OneAtATime(self._step_ready)
        self.used_perception_tick = -1  # tick of the perception the last decision used
        self.synced_returns = 0  # the partner's restarts this pusher has re-formed with
        self.box_seen_tick: int | None = None  # the last tick its fan saw the box
        self.box_lost = False
        self.starts = {robot: self._start_pose(robot) for robot in (PUSHER_LEFT, PUSHER_RIGHT)}
        self.state = core.initial_formation_state(
            self.starts[PUSHER_LEFT], self.starts[PUSHER_RIGHT]
        )
        self.next_tick = self.first_tick or 0
        self.states_published = -1
        self.command_key = self.keys.command(self.name)
        self.state_key = self.keys.state(self.name)
        self.shared_points = SharedPoints()

    # ---- wiring
    def wire(self) -> None:
        k, i = self.keys, self.inbound
        self.bus.subscribe(k.pose(self.name), i.handler(m.RobotPose, self._store(self.poses)))
        self.bus.subscribe(
            k.box_sensing(self.name), i.handler(m.BoxSensing, self._store(self.boxes))
        )
        self.bus.subscribe(k.clock, i.handler(m.ClockTick, self._store(self.clocks)))
        self.bus.subscribe(
            k.state(self.partner), i.handler(m.AgentState, self._store(self.partner_states))
        )
        self.bus.subscribe(k.perception, i.handler(m.Perception, self._store(self.perceptions)))
        self.bus.watch_alive(k.all_alive, self._on_alive)
        self.control.wire(self.bus, k, i)
        self.bus.declare_alive(k.alive(self.name))

    def _store(self, buffer: TickBuffer[M]) -> Callable[[M], None]:
        def put(msg: M) -> None:
            buffer.put(msg.header.tick, msg)
            self.step_ready()

        return put

    @property
    def gone(self) -> set[str]:
        return self.members.gone

    def _on_alive(self, key: str, alive: bool) -> None:
        returns = self.members.returns.get(self.partner, 0)
        track_peer(
            self.members, key, alive, out=self.out, keys=self.keys, sender=self.name,
            tick=self.next_tick, control_hz=self.view.sim.control_hz,
            run_over=self.control.finished.is_set(),
        )  # fmt: skip
        if self.members.returns.get(self.partner, 0) != returns:
            self.partner_states.clear()  # the poses of its previous life are nobody's now
        self.step_ready()

    # ---- readiness
    def _lockstep(self) -> bool:
        clock = self.clocks.latest()
        return clock is None or clock.clock == "lockstep"

    def _own_ready(self, tick: int) -> bool:
        return self.poses.has(tick) and self.boxes.has(tick) and self.clocks.has(tick)

    def _shared_ready(self, tick: int) -> bool:
        """Lockstep: the partner's state and the perception of tick-1, unless the sender is gone."""
        if tick == 0 or not self._lockstep():
            return True
        # Only a sender seen alive and then lost is not waited for: one whose token has not
        # reached us yet is not gone, and not waiting for it would make the run depend on timing.
        # A later tick of the same key settles it too (one sender's key arrives in order): a
        # restarted sender's first message says that its earlier ticks will never come.
        k = self.keys
        partner_ok = (
            self.partner_states.has(tick - 1)
            or self.partner_states.latest_tick >= tick
            or self.partner in self.gone
            or withheld(self.bus, k.state(self.partner), tick - 1)
        )
        watcher_ok = (
            self.perceptions.has(tick - 1)
            or self.perceptions.latest_tick >= tick
            or WATCHER in self.gone
            or withheld(self.bus, k.perception, tick - 1)
        )
        return partner_ok and watcher_ok

    def _step_ready(self) -> None:
        if not self._lockstep():
            newest = self.clocks.latest_tick
            if newest > self.next_tick and self._own_ready(newest):
                self.next_tick = newest  # realtime: act on the newest tick, skip the backlog
        while True:
            told = self.first_tick is not None
            self.next_tick = self.members.next_tick(self.next_tick, self.clocks.latest_tick, told)
            tick = self.next_tick
            if self.bus.faults is None and not self.clocks.has(tick):
                return  # without a fault plan nothing settles a tick before its clock arrives
            advance_faults(self.bus, tick)
            own = self._own_state(tick)
            if own == "wait":
                return
            self.members.handled(tick)
            # Blind, or the first tick of a restarted pusher: it knows nothing of tick-1.
            if own == "blind" or self.members.rejoining(tick):
                self.publish_state(tick)
                publish_stop(self.out, self.command_key, self.name, tick, self.view.sim.control_hz)
                self.next_tick += 1
                continue
            if not self._shared_ready(tick):
                self.publish_state(tick)  # now: the partner may be waiting for it
                return
            # The state (encoded before the decision: the mode it is in) and the command leave
            # back to back after it, one burst instead of a put before and one after.
            with self.out.burst():
                self.publish_state(tick)
                self.step(tick)
            self.next_tick += 1

    def _own_state(self, tick: int) -> str:
        k = self.keys
        return inputs_state(
            self.bus,
            tick,
            [
                (k.pose(self.name), self.poses.has(tick)),
                (k.box_sensing(self.name), self.boxes.has(tick)),
                (k.clock, self.clocks.has(tick)),
            ],
        )

    # ---- acting
    def publish_state(self, tick: int) -> None:
        if self.states_published >= tick:
            return
        # On a blind tick (a fault withheld this tick's pose) the newest pose known stands in:
        # the partner waits for this state and must not wait for ever.
        found = self.poses.latest_at_or_before(tick)
        if found is None:
            return
        self.states_published = tick
        pose_tick, pose_msg = found
        stamp = tick * (1_000_000_000 // self.view.sim.control_hz)
        key = self.state_key
        self.out.put(
            key,
            m.AgentState(
                header=self.out.header(key, tick, stamp),
                robot=self.name,
                pose=pose_msg.pose,
                pose_tick=pose_tick,
                mode=str(self.state.mode),
                # The perception its last decision used, not the newest that has arrived: that
                # one depends on timing, and recorded payloads must not.
                perception_tick=self.used_perception_tick,
            ),
        )

    def snapshot(self, tick: int) -> tuple[core.Pose, core.Pose, bool]:
        """Both pushers' poses of tick-1 (left, right) and whether the partner's is fresh.

        At tick 0 the start postures stand in (the paper's constraint 3: they are known).
        """
        own = self.starts[self.name]
        partner = self.starts[self.partner]
        fresh = tick == 0
        if tick > 0:
            own_msg = self.poses.get(tick - 1)
            if own_msg is not None:
                own = pose_of(own_msg.pose)
            found = self.partner_states.latest_at_or_before(tick - 1)
            if found is not None:
                partner = pose_of(found[1].pose)
                limit = self.view.strategy.partner_stale_ticks
                fresh = self.partner not in self.gone and not core.is_stale(
                    tick - 1, found[0], limit
                )
        pair = (own, partner) if self.side == "left" else (partner, own)
        return pair[0], pair[1], fresh

    def perception_view(self, tick: int) -> core.PerceptionView | None:
        found = self.perceptions.latest_at_or_before(tick - 1)
        self.used_perception_tick = -1 if found is None else found[0]
        if found is None or core.is_stale(
            tick - 1, found[0], self.view.strategy.perception_stale_ticks
        ):
            return None
        p = found[1]
        if not p.destination_valid:
            return None
        return core.PerceptionView(
            destination=core.Point(x_m=p.destination.x_m, y_m=p.destination.y_m),
            destination_vx_mps=p.destination_vx_mps,
            destination_vy_mps=p.destination_vy_mps,
            obstacle_points=self.shared_points.of(p.obstacle_points),
        )

    def _box_lost(self, tick: int, view: core.BoxView) -> bool:
        """The box-lost fail safe, with an event each time it starts or ends."""
        if core.box_seen(view):
            self.box_seen_tick = tick
        # Never seen yet: counted from the tick this pusher joined (it may start off the box).
        since = self.box_seen_tick if self.box_seen_tick is not None else self.members.joined_tick
        lost = core.box_lost(tick, since, self.view.strategy)
        if lost != self.box_lost:
            self.box_lost = lost
            key = self.keys.events(self.name)
            stamp = tick * (1_000_000_000 // self.view.sim.control_hz)
            kind, detail = (
                ("box_lost", f"not seen since tick {since}")
                if lost
                else ("box_found", "box seen again")
            )
            self.out.event(key, tick, stamp, kind, detail)
        return lost

    def _reform_after_partner_restart(self, tick: int) -> None:
        """A restarted partner starts from the initial formation state: so does this pusher,
        at the first decision that sees the partner's new life (its state of tick-1). Both then
        run the same function on the same inputs again and agree without negotiating."""
        returns = self.members.returns.get(self.partner, 0)
        if returns == self.synced_returns or not self.partner_states.has(tick - 1):
            return
        self.synced_returns = returns
        self.state = core.initial_formation_state(
            self.starts[PUSHER_LEFT], self.starts[PUSHER_RIGHT]
        )

    def _start_pose(self, robot: str) -> core.Pose:
        start = getattr(self.view.robots, robot)
        return core.Pose(x_m=start.x_m, y_m=start.y_m, theta_rad=start.theta_rad)

    def step(self, tick: int) -> None:
        pose_msg, box_msg, clock = self.poses.get(tick), self.boxes.get(tick), self.clocks.get(tick)
        assert pose_msg and box_msg and clock
        v = self.view
        self._reform_after_partner_restart(tick)
        left, right, partner_ok = self.snapshot(tick)
        perception = self.perception_view(tick)
        self.state = core.formation_step(
            self.state, left, right, perception, v.strategy, v.robot, v.box, partner_ok=partner_ok
        )
        partner = right if self.side == "left" else left
        box_view = core.BoxView(
            angle_min_rad=box_msg.angle_min_rad,
            angle_increment_rad=box_msg.angle_increment_rad,
            range_max_m=box_msg.range_max_m,
            ranges_m=tuple(box_msg.ranges_m),
            in_contact=box_msg.in_contact,
        )
        own = pose_of(pose_msg.pose)
        wheels = core.pusher_wheels(
            self.state, self.side, own, partner, box_view, v.strategy, v.robot, v.box
        )
        if self._box_lost(tick, box_view):
            wheels = core.WheelSpeeds(0.0, 0.0)
        key = self.command_key
        self.out.put(
            key,
            m.WheelCommand(
                header=self.out.header(key, tick, clock.sim_time_ns),
                robot=self.name,
                phi_l_radps=wheels.phi_l_radps,
                phi_r_radps=wheels.phi_r_radps,
            ),
        )


class SharedPoints:
    """The perception's obstacle points as core Points, rebuilt only when they changed.

    The watcher's map changes on a fraction of ticks, but every tick brings a new message:
    comparing its point list with the last one (msgspec compares in C) is several times
    cheaper than building a few hundred Points, and handing out the same tuple lets the
    strategy's caches recognise the same points by identity. Reuse is exact: equal floats
    are the same bits except 0.0 and -0.0, so a tuple holding a zero is never reused (NaN
    cannot pass the decoder's validation).
    """

    def __init__(self) -> None:
        self._source: list[m.Point] | None = None
        self._points: tuple[core.Point, ...] = ()
        self._reusable = False

    def of(self, source: list[m.Point]) -> tuple[core.Point, ...]:
        if source is not self._source and not (self._reusable and source == self._source):
            self._points = tuple([core.Point(q.x_m, q.y_m) for q in source])
            self._reusable = all(p.x_m != 0.0 and p.y_m != 0.0 for p in self._points)
        self._source = source
        return self._points


async def serve(args: argparse.Namespace, view: AgentView, name: str) -> None:
    loop = asyncio.get_running_loop()
    with open_bus(process.bus_config(args), loop) as bus:
        pusher = Pusher(bus, RunKeys(args.run_id), view, name, first_tick=args.first_tick)
        process.install_faults(bus, args, name, pusher.keys)
        if bus.faults is not None:
            bus.faults.on_withheld(pusher.step_ready)
        pusher.wire()
        await pusher.control.finished.wait()
        report_rejections(pusher.out, pusher.keys, name, pusher.inbound)
        await asyncio.sleep(0.1)  # let the event leave before the session closes


def main(args: argparse.Namespace, name: str) -> int:
    try:
        view = load_agent_view(args.scenario)
    except ScenarioError as err:
        print(f"pushwatch {name}: {err}", file=__import__("sys").stderr)
        return 2
    return process.run(lambda: serve(args, view, name), args.parent_pid)


__all__ = ["main", "pose2"]
