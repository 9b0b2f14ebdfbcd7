"""The spare shell: the agent of a robot that holds no role (``role = "spare"``).

A spare waits where it stands, wheels at 0, and answers every tick as the other agents do, so
a lockstep run never waits for it: per tick k, once its own pose and the clock of tick k are
in, its state (pose of tick k, mode ``spare``) and a zero wheel command leave in one burst. It
watches its team's tokens like every agent (the simulator waits for each agent's word that it
saw a planned kill or restart).

Its seat in the role auction (role_seat.py) bids for vacant roles it is able to hold; the tick
it is awarded one, its process hands over to the shell of that role (robot.py), which takes
the role over from where the spare stands. Started on its own (no process around it) it stays
a spare.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from bus_schemas.roles import SPARE
from bus_schemas.scenario import AgentView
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
    track_peer,
)
from pushwatch.nodes.role_seat import RoleSeat, Shared

M = TypeVar("M", bound=m.Message)

SPARE_MODE = SPARE  # the mode its state says: no role, waiting


@dataclass
class Spare:
    bus: Bus
    keys: RunKeys
    view: AgentView
    crew: Crew  # its robot is crew.me
    first_tick: int | None = None  # --first-tick: a restarted spare joins the run there
    unseen_limit_s: float = UNSEEN_LIMIT_S  # --unseen-limit-s: see RunControl
    gone_at_start: tuple[str, ...] = ()  # --gone: peers down as it (re)starts
    shared: Shared | None = None  # a shell of the robot's process (robot.py): its parts

    decides_from_previous_tick = False  # see agent_shell.AgentNode

    def __post_init__(self) -> None:
        self.name = name = self.crew.me.id
        self.out = self.shared.out if self.shared else Outbox(self.bus, name)
        self.inbound = self.shared.inbound if self.shared else Inbound()
        self.control = (
            self.shared.control if self.shared else RunControl(unseen_limit_s=self.unseen_limit_s)
        )
        k, inputs = self.keys, TickInputs(self.bus)
        self.poses: TickBuffer[m.RobotPose] = inputs.buffer(k.pose(name))
        self.clocks: TickBuffer[m.ClockTick] = inputs.buffer(k.clock)
        self.inputs = inputs
        if self.shared is not None:
            self.members = self.shared.members
        else:
            self.members = Membership()
            self.members.start_gone(self.gone_at_start)
        self.step_ready = OneAtATime(self._step_ready)
        self.next_tick = self.first_tick or 0
        self.period_ns = 1_000_000_000 // self.view.sim.control_hz
        self.command_key = k.command(name)
        self.state_key = k.state(name)
        self.answer_keys = (self.state_key, self.command_key)  # sent again when asked again
        self.seat = self.shared.seat if self.shared else RoleSeat(
            self.bus, k, inputs, self.out, self.inbound, self.view, self.crew, self.members,
            on_heard=self.step_ready,
        )  # fmt: skip

    def wire(self) -> None:
        k, i = self.keys, self.inbound
        self.bus.subscribe(k.pose(self.name), i.handler(m.RobotPose, self._store(self.poses)))
        self.bus.subscribe(k.clock, i.handler(m.ClockTick, self._on_clock))
        self.bus.watch_alive(k.all_alive, self._on_alive)
        if self.shared is None:  # else the robot's process (robot.py) wires them, once
            self.seat.wire()
            self.control.wire(self.bus, k, i, self.name)
            self.bus.declare_alive(k.alive(self.name))  # last: everything above is ready to receive

    def _store(self, buffer: TickBuffer[M]) -> Callable[[M], None]:
        def put(msg: M) -> None:
            buffer.put(msg.header.tick, msg)
            self.step_ready()

        return put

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

    def _step_ready(self) -> None:
        newest = self.clocks.latest()
        if newest and newest.clock == "realtime" and newest.header.tick > self.next_tick:
            self.next_tick = newest.header.tick  # realtime: the newest tick, skip the backlog
        while True:
            self.next_tick = self.members.next_tick(self.next_tick, self.clocks.latest_tick)
            tick = self.next_tick
            if not self.clocks.has(tick) and not self.inputs.settles_unarrived:
                return  # nothing settles a tick before its clock arrives
            self.inputs.begin(tick, self.clocks.latest_tick)
            if readiness(tick, (self.poses, self.clocks)) is Readiness.WAIT:
                return
            self.members.handled(tick)
            if not self.seat.ready(tick, lockstep=self._lockstep()):
                return  # the team's role drafts of tick - 1 first
            pose = self.poses.get(tick)
            acting = self.seat.decide(tick, None if pose is None else pose.pose)
            if acting is not None and self.shared is not None:
                self.shared.hand_over(acting, tick)  # its new shell acts from this tick
                return
            self.step(tick)
            self.next_tick += 1

    def _lockstep(self) -> bool:
        clock = self.clocks.latest()
        return clock is None or clock.clock == "lockstep"

    def step(self, tick: int) -> None:
        stamp = tick * self.period_ns
        with self.out.burst():  # the command last, as every agent sends it
            self.publish_state(tick, stamp)
            key = self.command_key
            self.out.put(
                key,
                m.WheelCommand(
                    header=self.out.header(key, tick, stamp),
                    robot=self.name,
                    phi_l_radps=0.0,
                    phi_r_radps=0.0,
                ),
            )

    def publish_state(self, tick: int, stamp: int) -> None:
        """Its pose of the tick; a withheld one: the newest known; none yet: the start posture,
        said as no pose (``has_pose``), as a pusher says it."""
        found = self.poses.latest_at_or_before(tick)
        me = self.crew.me
        start = m.Pose2(x_m=me.x_m, y_m=me.y_m, theta_rad=me.theta_rad)
        pose_tick, pose = (0, start) if found is None else (found[0], found[1].pose)
        key = self.state_key
        self.out.put(
            key,
            m.AgentState(
                header=self.out.header(key, tick, stamp),
                robot=self.name,
                pose=pose,
                pose_tick=pose_tick,
                mode=SPARE_MODE,
                perception_tick=-1,
                has_pose=found is not None,
            ),
        )


__all__ = ["SPARE_MODE", "Spare"]
