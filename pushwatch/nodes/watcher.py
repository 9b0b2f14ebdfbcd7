"""The watcher shell: the agent of the robot that holds the watcher role (``pushwatch agent
<id>``, ``watcher`` in a table-form scenario). It maps obstacles with its lidar, sees the truck,
shares both, drives itself.

Per tick k, once its own pose, scan, sighting and the clock of tick k are in, it updates its map,
publishes the shared perception of tick k, and its wheel command of tick k.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from agents import strategy as core
from agents.strategy.scouting import FormationSeen
from agents.strategy.vacancy import announces_docked
from agents.strategy.watcher_takeover import (
    initial_watcher_takeover_memory,
    takeover_station,
    watcher_takeover_tick,
)
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from bus_schemas.roles import SPARE, WATCHER_ROLE, team_roles
from bus_schemas.scenario import AgentView
from bus_schemas.team import with_capability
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
    publish_stop,
    track_peer,
)
from pushwatch.nodes.role_seat import RoleSeat, Shared

__all__ = ["Watcher", "add_arguments"]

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
    shared: Shared | None = None  # a shell of the robot's process (robot.py): its parts
    taking_over: bool = False  # it won the role: it drives to the station and maps again first

    decides_from_previous_tick = False  # see agent_shell.AgentNode

    def __post_init__(self) -> None:
        self.name = name = self.crew.me.id
        self.out = self.shared.out if self.shared else Outbox(self.bus, name)
        self.inbound = self.shared.inbound if self.shared else Inbound()
        self.control = (
            self.shared.control if self.shared else RunControl(unseen_limit_s=self.unseen_limit_s)
        )
        k, inputs = self.keys, TickInputs(self.bus)
        self.inputs = inputs
        self.poses: TickBuffer[m.RobotPose] = inputs.buffer(k.pose(name))
        self.scans: TickBuffer[m.LidarScan] = inputs.buffer(k.lidar(name))
        self.sightings: TickBuffer[m.TargetSighting] = inputs.buffer(k.target(name))
        self.clocks: TickBuffer[m.ClockTick] = inputs.buffer(k.clock)
        v = self.view
        self.config = core.WatcherConfig(
            params=v.strategy, robot=v.robot, sensors=v.sensors, box=v.box
        )
        self.memory = core.initial_watcher_memory(v.strategy)
        self.takeover = initial_watcher_takeover_memory(v.strategy) if self.taking_over else None
        # The pushers' states: whether a pusher role's new holder is at the box yet, and (a
        # new watcher) where the formation is. Read only when a pusher role was awarded.
        self.pusher_states: dict[str, TickBuffer[m.AgentState]] = {
            robot: inputs.buffer(k.state(robot), keep=8)
            for robot in with_capability(self.crew.team, "push")
            if robot != name
        }
        self.docked: set[tuple[str, int]] = set()  # (holder, claim tick) seen at the box
        self.pusher_roles = tuple(r for r in team_roles(v.roles.pushers) if r != WATCHER_ROLE)
        self.next_tick = self.first_tick or 0
        if self.shared is not None:
            self.members = self.shared.members
        else:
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
        self.seat = self.shared.seat if self.shared else RoleSeat(
            self.bus, k, inputs, self.out, self.inbound, v, self.crew, self.members,
            on_heard=self.step_ready,
        )  # fmt: skip

    def wire(self) -> None:
        k, i, name = self.keys, self.inbound, self.name
        self.bus.subscribe(k.pose(name), i.handler(m.RobotPose, self._store(self.poses)))
        self.bus.subscribe(k.lidar(name), i.handler(m.LidarScan, self._store(self.scans)))
        self.bus.subscribe(k.target(name), i.handler(m.TargetSighting, self._store(self.sightings)))
        self.bus.subscribe(k.clock, i.handler(m.ClockTick, self._on_clock))
        for robot, buffer in self.pusher_states.items():
            self.bus.subscribe(k.state(robot), i.handler(m.AgentState, self._store(buffer)))
        self.bus.watch_alive(k.all_alive, self._on_alive)
        if self.shared is None:  # else the robot's process (robot.py) wires them, once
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
            pose = self.poses.get(tick)
            acting = self.seat.decide(tick, None if pose is None else pose.pose)
            if acting != WATCHER_ROLE and acting is not None and self.shared is not None:
                self.shared.hand_over(acting, tick)  # its new shell acts from this tick
                return
            if acting == WATCHER_ROLE and not self._pushers_settled(tick):
                return  # a pusher role's new holder: its state of tick - 1 first
            self.step(tick, blind=self._blind(tick, own), acting=acting == WATCHER_ROLE)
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

    # ---- the pushers, as the role auction says who they are
    def _awaited(self) -> list[str]:
        """The pusher roles' holders whose state of the tick before this one is read: all of
        them (the watcher scouts the formation's corridor from their poses, scouting.py; a new
        holder's state says whether it is at the box; a new watcher drives round them)."""
        awaited = []
        for role in self.pusher_roles:
            holder = self.seat.holder(role)
            if holder is None or holder not in self.pusher_states:
                continue
            awaited.append(holder)
        return awaited

    def _pushers_settled(self, tick: int) -> bool:
        """Lockstep: the awaited holders' states of tick-1 are in or will not come (each left
        before its command of tick-1: nothing of this tick waits for it)."""
        if tick == 0 or not self._lockstep():
            return True
        return all(
            self.pusher_states[robot].has(tick - 1)
            or self.pusher_states[robot].latest_tick >= tick
            or self.members.was_gone_at(robot, tick - 1)
            or self.pusher_states[robot].withheld(tick - 1)
            for robot in self._awaited()
        )

    def _pushers_gone(self, tick: int) -> tuple[str, ...]:
        """What the watcher holds for (watcher_tick's ``pushers_gone``): a pusher role's holder
        that is gone, a vacant role (by its name), and a new holder not at the box yet."""
        gone: list[str] = []
        for role in self.pusher_roles:
            holder = self.seat.holder(role)
            if holder is None:
                gone.append(role)
            elif holder in self.members.gone or (
                self.seat.claim_of(role) > 0 and not self._at_box(holder, role, tick)
            ):
                gone.append(holder)
        return tuple(sorted(gone))

    def _at_box(self, holder: str, role: str, tick: int) -> bool:
        """Whether ``holder`` is at the box in ``role``: held from the start, or its state of
        tick-1 (or the newest before) since its award says a pusher's mode."""
        claim = self.seat.claim_of(role)
        if claim == 0 or (holder, claim) in self.docked:
            return True
        buffer = self.pusher_states.get(holder)
        found = None if buffer is None else buffer.latest_at_or_before(tick - 1)
        if found is None or found[0] < claim or not announces_docked(found[1].mode):
            return False
        if found[1].mode == SPARE:
            return False
        self.docked.add((holder, claim))
        return True

    def _pair_at_box(self, tick: int) -> bool:
        """Every pusher role held, by a holder at the box (not one still on its way there)."""
        holders = [(self.seat.holder(role), role) for role in self.pusher_roles]
        return all(h is not None and self._at_box(h, role, tick) for h, role in holders)

    def _pusher_poses(self, tick: int) -> tuple[core.Pose, ...]:
        poses = []
        for role in self.pusher_roles:
            holder = self.seat.holder(role)
            buffer = None if holder is None else self.pusher_states.get(holder)
            found = None if buffer is None else buffer.latest_at_or_before(tick - 1)
            if found is not None:
                poses.append(found[1].pose)
        return tuple(poses)

    def _formation(self, tick: int) -> FormationSeen | None:
        """The formation as the pusher roles' holders' states of tick-1 (or the newest
        before) said it, whose corridor the watcher scouts (agents/strategy/scouting.py);
        None with a pusher role vacant, gone or not at the box yet, or a state missing."""
        if self._pushers_gone(tick) or len(self.pusher_roles) != 2:
            return None
        states = []
        for role in self.pusher_roles:
            holder = self.seat.holder(role)
            buffer = None if holder is None else self.pusher_states.get(holder)
            found = None if buffer is None else buffer.latest_at_or_before(tick - 1)
            if found is None:
                return None
            states.append(found[1])
        request = next((st.scout_request for st in states if st.scout_request), None)
        return FormationSeen(states[0].pose, states[1].pose, states[0].mode, request)

    def _take_over(self, tick: int, readings: core.WatcherReadings | None) -> core.WatcherOutput:
        """A new watcher's tick: to its station ahead of the formation, mapping from an empty
        map; from the tick it is there, the watcher's own ticks with the map it made."""
        takeover = self.takeover
        assert takeover is not None
        pushers = self._pusher_poses(tick)
        v = self.view
        at_box = len(pushers) == 2 and self._pair_at_box(tick)
        fallback = self.seat.station(WATCHER_ROLE)
        station = takeover_station(
            pushers, v.box, v.robot.radius_m, takeover, fallback, at_box=at_box
        )
        out = watcher_takeover_tick(
            self.config, v.box, tick, readings, station, pushers, takeover, at_box=at_box
        )
        stamp = tick * (1_000_000_000 // v.sim.control_hz)
        for kind, detail in out.events:
            self.out.event(self.keys.events(self.name), tick, stamp, kind, detail)
        self.takeover = out.memory
        if out.memory.ready_tick is not None:  # the watcher from now on
            self.memory, self.takeover = out.memory.watcher, None
        return out.output

    def step(self, tick: int, *, blind: bool, acting: bool = True) -> None:
        hz = self.view.sim.control_hz
        if not acting:
            self.stand_down(tick)
            return
        readings = None if blind else self.readings_of(tick)
        if self.takeover is not None:
            result = self._take_over(tick, readings)
        else:
            gone = self._pushers_gone(tick)
            seen = self._formation(tick)
            result = core.watcher_tick(self.config, tick, readings, gone, self.memory, seen)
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
        acted = self.memory.acted_pose
        near_y_m = self.crew.me.y_m if acted is None else acted.y_m  # coverage kept near it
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
                coverage=None
                if view.coverage is None
                else core.coverage_message(view.coverage, near_y_m),
            ),
        )
