"""The pusher shell: the agent of a robot that holds pusher_1 (the paper's q2, the left: the
process ``pusher_l`` of a table-form scenario) or pusher_2 (q3, the right: ``pusher_r``).

It never sees obstacles or the destination except through the watcher's shared perception.
With the watcher role unfilled — its holder silent for the grace and no spare able to take it
(agents/roles/unfilled.py, from the renewals its seat waits for) — it tells the tick function
so (``PusherInputs.no_watcher``), which goes on with the last map while that is safe
(agents/strategy/degraded.py); its states then go on announcing the last perceptions it holds.

Per tick k it first publishes its state (pose of tick k, the mode it is in, and the perception
ticks it holds up to k-1: in lockstep once the perception of k-1 is settled, so that what it
announces does not depend on timing), then decides. The formation decision uses a *snapshot of
tick k-1*: both pushers' states of k-1 (its own, kept here, and the partner's) — the poses they
carry and the newest perception both announced holding (agents/strategy/agreement.py). Both
pushers so run the same pure function on the same inputs and reach the same mode without
negotiating, also when each lost different perceptions, and nobody waits for a message
published in the same tick: in lockstep, everything a pusher needs at tick k was published
before the simulator released tick k.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import TypeVar

from agents import strategy as core
from agents.roles.unfilled import Said, unfilled
from agents.strategy.degraded import LastWatch
from agents.strategy.takeover import (
    TakeoverConfig,
    TakeoverInputs,
    TakeoverMemory,
    takeover_tick,
)
from agents.strategy.vacancy import Hold, PusherRoleStatus, formation_hold
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from bus_schemas.roles import SPARE, WATCHER_ROLE, pusher_role
from bus_schemas.scenario import AgentView
from bus_schemas.team import initial_holder, with_capability
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.ticks import Readiness, TickBuffer, TickInputs, readiness
from pushwatch.bus.zenoh_bus import Bus
from pushwatch.nodes.agent_shell import (
    PEER_BACK,
    PEER_RESTARTED,
    UNSEEN_LIMIT_S,
    Crew,
    Inbound,
    Membership,
    OneAtATime,
    RunControl,
    publish_stop,
    report_membership,
    track_peer,
)
from pushwatch.nodes.role_seat import RoleSeat, Shared
from pushwatch.nodes.test_only import disabled_failsafes, warn_if_weakened

M = TypeVar("M", bound=m.Message)


@dataclass
class Pusher:
    bus: Bus
    keys: RunKeys
    view: AgentView
    crew: Crew  # its robot is crew.me, holding pusher_1 or pusher_2
    side: core.PusherSide  # "left" (pusher_1) or "right" (pusher_2): agent_shell.side_of
    first_tick: int | None = None  # --first-tick: a restarted pusher joins the run there
    unseen_limit_s: float = UNSEEN_LIMIT_S  # --unseen-limit-s: see RunControl
    gone_at_start: tuple[str, ...] = ()  # --gone: peers down as it (re)starts
    shared: Shared | None = None  # a shell of the robot's process (robot.py): its parts
    taking_over: bool = False  # it won the role: it docks at the vacant side first
    slot: int = 0  # pusher i of k (0: by ``side``, the outer one); k > 2: agents/strategy/k_pushers

    decides_from_previous_tick = True  # see agent_shell.AgentNode

    def __post_init__(self) -> None:
        crew = self.crew
        self.name = crew.me.id
        # The partner and the watcher: the robots that hold the other pusher role and the
        # watcher's, as the role auction says each tick (_follow_roles); at first the start's.
        self.pushers = self.view.roles.pushers
        slot = self.slot or (1 if self.side == "left" else self.pushers)
        self.role = pusher_role(slot)
        # The partner is the other outer pusher (k = 2: the other one); for one between them,
        # pusher_1. The pushers beside those two (k > 2) are its peers, by slot.
        self.other_role = pusher_role(self.pushers if slot == 1 else 1)
        self.partner = crew.left if self.other_role == pusher_role(1) else crew.right
        self.peer_roles = {
            i: pusher_role(i)
            for i in range(1, self.pushers + 1)
            if pusher_role(i) not in (self.role, self.other_role)
        }
        self.peers = {i: _initial_holder(crew, role) for i, role in self.peer_roles.items()}
        self.watcher = crew.watcher
        self.returns_heard: list[tuple[str, str, int]] = []  # (change, peer, its tick)
        self.out = self.shared.out if self.shared else Outbox(self.bus, self.name)
        self.inbound = self.shared.inbound if self.shared else Inbound()
        self.control = (
            self.shared.control if self.shared else RunControl(unseen_limit_s=self.unseen_limit_s)
        )
        k, inputs = self.keys, TickInputs(self.bus)
        self.inputs = inputs
        self.poses: TickBuffer[m.RobotPose] = inputs.buffer(k.pose(self.name))
        self.boxes: TickBuffer[m.BoxSensing] = inputs.buffer(k.box_sensing(self.name))
        self.clocks: TickBuffer[m.ClockTick] = inputs.buffer(k.clock)
        # Every other robot's states (any may become the partner; the others are kept clear
        # of while docking); those that carry no pose (it has read none yet) apart: they
        # settle the wait for their tick, and are otherwise as lost.
        others = [robot for robot in crew.robots if robot != self.name]
        self.states_of: dict[str, TickBuffer[m.AgentState]] = {
            robot: inputs.buffer(k.state(robot)) for robot in others
        }
        self.blanks_of: dict[str, TickBuffer[m.AgentState]] = {
            robot: TickBuffer(keep=4) for robot in others
        }
        self.partner_states = self.states_of[self.partner]
        self.partner_blank = self.blanks_of[self.partner]
        # The perceptions of every robot that can watch, by sender: the watcher's are used.
        self.perceptions_of: dict[str, TickBuffer[m.Perception]] = {
            robot: inputs.buffer(k.perception_of(robot))
            for robot in with_capability(crew.team, "watch")
            if robot != self.name
        }
        self.perceptions = self.perceptions_of[self.watcher]
        # The same perceptions as the strategy takes them, converted once on arrival.
        self.views: TickBuffer[core.PerceptionView] = TickBuffer()
        # What each of its own states announced holding (the next tick decides from it), and
        # the pose each carried (the partner decides from the same one); kept as long as the
        # formation may still step over their snapshots (agents/strategy/snapshots.py).
        self.announced: TickBuffer[core.HeldPerceptions] = TickBuffer(keep=core.STATE_RECORD_TICKS)
        self.state_poses: TickBuffer[core.Pose] = TickBuffer(keep=core.STATE_RECORD_TICKS)
        self.own_records = OwnRecords(self.state_poses, self.announced)
        self.partner_records = PartnerRecords(self.partner_states)
        self.taking: TakeoverMemory | None = TakeoverMemory() if self.taking_over else None
        self.take_config = TakeoverConfig.for_pair(
            self.side, 0.0, self.view.robot, self.view.box
        )  # the spacing is the formation's, set below with the config
        self.own_joined: int | None = None  # the tick after it docked (a takeover)
        self.docking_mode: str | None = None  # the mode its state of the docking tick said
        if self.shared is not None:
            self.members = self.shared.members
        else:
            self.members = Membership()
            self.members.start_gone(self.gone_at_start)
        self.step_ready = OneAtATime(self._step_ready)
        self.used_perception_tick = -1  # tick of the perception the last decision used
        self.no_watcher: LastWatch | None = None  # the watcher role unfilled (this tick's)
        self.capabilities = {r.id: frozenset(r.capabilities) for r in crew.team}
        v = self.view
        self.weakened = disabled_failsafes()
        warn_if_weakened(self.name, self.weakened)
        self.config = core.PusherConfig(
            side=self.side,
            start_left=_start_pose(crew, crew.left),
            start_right=_start_pose(crew, crew.right),
            between_starts=tuple(
                _start_pose(crew, _initial_holder(crew, pusher_role(i)))
                for i in range(2, self.pushers)
            ),
            slot=slot if 1 < slot < self.pushers else 0,
            params=v.strategy,
            robot=v.robot,
            box=v.box,
            control_hz=v.sim.control_hz,
            map_allowance_m=core.map_allowance_m(v.noise, v.sensors, v.strategy.map_resolution_m),
            heading_sigma_rad=v.noise.pose_sigma_rad,
            box_lost_stop="box_lost" not in self.weakened,
            agreed_perception="agreement" not in self.weakened,
        )
        self.memory = core.initial_pusher_memory(self.config)
        spacing = self.config.initial_formation().spacing_m
        self.take_config = TakeoverConfig.for_slot(
            slot, self.config.partner_slot, self.pushers, spacing, v.robot, v.box
        )
        self.next_tick = self.first_tick or 0
        self.states_published = -1
        self.command_key = self.keys.command(self.name)
        self.state_key = self.keys.state(self.name)
        self.answer_keys = (self.state_key, self.command_key)  # sent again when asked again
        self.seat = self.shared.seat if self.shared else RoleSeat(
            self.bus, k, inputs, self.out, self.inbound, v, crew, self.members,
            on_heard=self.step_ready,
        )  # fmt: skip

    # ---- wiring
    def wire(self) -> None:
        k, i = self.keys, self.inbound
        self.bus.subscribe(k.pose(self.name), i.handler(m.RobotPose, self._store(self.poses)))
        self.bus.subscribe(
            k.box_sensing(self.name), i.handler(m.BoxSensing, self._store(self.boxes))
        )
        self.bus.subscribe(k.clock, i.handler(m.ClockTick, self._on_clock))
        for robot in self.states_of:
            self.bus.subscribe(k.state(robot), i.handler(m.AgentState, self._on_state))
        for robot in self.perceptions_of:
            self.bus.subscribe(k.perception_of(robot), i.handler(m.Perception, self._on_perception))
        self.bus.watch_alive(k.all_alive, self._on_alive)
        if self.shared is None:  # else the robot's process (robot.py) wires them, once
            self.seat.wire()
            self.control.wire(self.bus, k, i, self.name)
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
        change = track_peer(
            self.members, key, alive, out=self.out, keys=self.keys, sender=self.name,
            tick=self.next_tick, control_hz=self.view.sim.control_hz,
            run_over=self.control.finished.is_set(), robots=self.crew.robots,
        )  # fmt: skip
        partner = self.partner
        back = change == PEER_BACK and key.rsplit("/", 1)[-1] == partner
        if back and self.members.awaits_word_from(partner):
            # Restarted, or back from a cut link? Its next state says (_on_partner_state);
            # until then what it said before is not taken for its word of now.
            self.partner_states.set_aside()
        self.step_ready()

    def _heard(self, peer: str, seq: int, tick: int) -> str | None:
        """A message of ``peer``: after a loss, an event saying how it came back, stamped with
        the message's tick. It leaves with the step of the next tick (:meth:`_tell_returns`):
        when it arrives, this pusher may be at that tick or the next (a peer gone at the tick
        before is not waited for), so sent at once it fell before or after that step's own
        events, and the events' numbers differed from run to run."""
        change = self.members.heard(peer, seq, tick)
        if change is not None:
            self.returns_heard.append((change, peer, tick))
        return change

    def _tell_returns(self, tick: int) -> None:
        """Before the step of ``tick``, the returns heard in messages of earlier ticks: each
        of those arrived before this tick's clock (in lockstep a peer's message of tick k
        leaves before its command of k, which the simulator waits for to release k + 1)."""
        due = [heard for heard in self.returns_heard if heard[2] < tick]
        self.returns_heard = [heard for heard in self.returns_heard if heard[2] >= tick]
        for change, peer, at in due:
            if not self.control.finished.is_set():
                hz = self.view.sim.control_hz
                report_membership(self.out, self.keys, self.name, change, peer, at, hz)

    def _on_state(self, state: m.AgentState) -> None:
        robot = state.header.sender
        states, blank = self.states_of.get(robot), self.blanks_of.get(robot)
        if states is None or blank is None:
            return  # not of its team (its own key carries its own sender)
        if robot == self.partner:  # how a lost partner came back: its numbers say
            change = self._heard(robot, state.header.seq, state.header.tick)
            if change == PEER_RESTARTED:
                states.clear()  # the poses of its previous life are nobody's now
                blank.clear()
            elif change is not None:
                states.take_back()  # the same life: its history stands
        if state.has_pose:
            states.put(state.header.tick, state)
        else:
            blank.put(state.header.tick, state)
        self.step_ready()

    def _on_perception(self, perception: m.Perception) -> None:
        # A restarted watcher maps again; until it shares a perception, the last one stands in
        # (stale after perception_stale_ticks) either way: telling them apart is for the record.
        robot, tick = perception.header.sender, perception.header.tick
        buffer = self.perceptions_of.get(robot)
        if buffer is None:
            return
        if robot == self.watcher:
            self._heard(robot, perception.header.seq, tick)
        buffer.put(tick, perception)
        # Only the watcher's: a robot that said (its renewal of that tick, which left before)
        # it acted in another role shares none; one whose renewal has not come is taken at
        # its word while it is the watcher this pusher knows.
        if self.seat.acted_in(robot, WATCHER_ROLE, tick) and (
            robot == self.watcher or self.seat.said(robot, tick) == WATCHER_ROLE
        ):
            self.views.put(tick, self._view(perception))
        self.step_ready()

    def _follow_roles(self) -> None:
        """The partner and the watcher as the role auction says after this tick's decision
        (a vacant role: the last holder stands, gone, until one is awarded)."""
        partner = self.seat.holder(self.other_role)
        if partner is not None and partner != self.partner and partner in self.states_of:
            self.partner = partner
            self.partner_states = self.states_of[partner]
            self.partner_blank = self.blanks_of[partner]
            self.partner_records = PartnerRecords(self.partner_states)
        for i, role in self.peer_roles.items():
            holder = self.seat.holder(role)
            if holder is not None and holder in self.states_of:
                self.peers[i] = holder
        watcher = self.seat.holder(WATCHER_ROLE)
        if watcher is not None and watcher != self.watcher and watcher in self.perceptions_of:
            self.watcher = watcher
            self.perceptions = self.perceptions_of[watcher]

    def _on_clock(self, clock: m.ClockTick) -> None:
        """A clock tick; one of a tick already answered, numbered anew, is the simulator asking
        again (a link was cut, the answer may be lost): the same answer again, as it was."""
        tick = clock.header.tick
        known = self.clocks.get(tick)
        self.clocks.put(tick, clock)
        if known is not None and known.header.seq != clock.header.seq:
            if tick < self.next_tick:
                self.out.resend(self.seat.said_keys + self.answer_keys)
            elif tick <= self.states_published:  # its state is out, its decision waits
                self.out.resend((self.state_key,))
        self.step_ready()

    # ---- readiness
    def _lockstep(self) -> bool:
        clock = self.clocks.latest()
        return clock is None or clock.clock == "lockstep"

    def _own_ready(self, tick: int) -> bool:
        return self.poses.has(tick) and self.boxes.has(tick) and self.clocks.has(tick)

    def _shared_ready(self, tick: int) -> bool:
        """Lockstep: the partner's state of tick-1, unless the partner is gone (the perception
        of tick-1 is settled before: :meth:`_perception_settled`)."""
        if tick == 0 or not self._lockstep():
            return True
        return all(
            self._state_settled(robot, tick) for robot in (self.partner, *self.peers.values())
        )

    def _state_settled(self, robot: str, tick: int) -> bool:
        """Lockstep: ``robot``'s state of tick-1 is in or will not come (the partner's; with k >
        2 pushers each peer's too)."""
        states, blank = self.states_of[robot], self.blanks_of[robot]
        # Only a sender seen alive and then lost is not waited for: one whose token has not
        # reached us yet is not gone, and not waiting for it would make the run depend on timing.
        # A later tick of the same key settles it too (one sender's key arrives in order): a
        # restarted sender's first message says that its earlier ticks will never come.
        # A state without a pose settles its tick as well: the partner has read none yet.
        return (
            states.has(tick - 1)
            or states.latest_tick >= tick
            or blank.has(tick - 1)
            or blank.latest_tick >= tick
            or self.members.was_gone_at(robot, tick - 1)  # sent nothing for it
            or states.withheld(tick - 1)
        )

    def _perception_settled(self, tick: int) -> bool:
        """Lockstep: the perception of tick-1 arrived or will not come, so what this pusher
        holds up to tick-1 — what its state of tick announces — no longer depends on timing.
        Nothing of this tick waits for it: the watcher publishes it before its command of
        tick-1, which the simulator had before it released this tick.

        A watcher gone at tick-1 sent nothing for it, also when it is back at this tick (a
        restart: its new life begins here, and its first perception, of this tick, may be
        delayed or lost: it cannot be what settles tick-1). Nor is anything of the ticks before
        this pusher joined (a restart): it was not there to hear it, and announces none of it."""
        joined = self.members.joined_tick
        if tick == 0 or not self._lockstep() or (joined is not None and tick <= joined):
            return True
        return (
            self.perceptions.has(tick - 1)
            or self.perceptions.latest_tick >= tick
            or self.members.was_gone_at(self.watcher, tick - 1)
            or not self.seat.acted_in(self.watcher, WATCHER_ROLE, tick - 1)
            or self.perceptions.withheld(tick - 1)
        )

    def _step_ready(self) -> None:
        if not self._lockstep():
            newest = self.clocks.latest_tick
            if newest > self.next_tick and self._own_ready(newest):
                self.next_tick = newest  # realtime: act on the newest tick, skip the backlog
        while True:
            self.next_tick = self.members.next_tick(self.next_tick, self.clocks.latest_tick)
            tick = self.next_tick
            if not self.clocks.has(tick) and not self.inputs.settles_unarrived:
                return  # nothing settles a tick before its clock arrives
            self.inputs.begin(tick, self.clocks.latest_tick)
            own = readiness(tick, (self.poses, self.boxes, self.clocks))
            if own is Readiness.WAIT:
                return
            self.members.handled(tick)
            if not self.seat.ready(tick, lockstep=self._lockstep()):
                return  # the team's role drafts of tick - 1 first
            pose = self.poses.get(tick)
            role = self.seat.decide(tick, None if pose is None else pose.pose)
            if role not in (self.role, None) and self.shared is not None:
                self.shared.hand_over(role, tick)  # its new shell acts from this tick
                return
            acting = role == self.role
            self._follow_roles()
            self.no_watcher = self._unfilled_watcher(tick)
            if not self._perception_settled(tick):
                return  # the state says what this pusher holds up to tick-1: settled first
            # Blind (beyond a withheld own pose: the tick function dead-reckons that), or the
            # first tick of a restarted pusher: it stops; the partner may be waiting for this
            # state, so it leaves now.
            # Not acting in its role (another's claim stands, a restart still listening): the
            # same, it stands still.
            if self._blind(tick, own) or self.members.rejoining(tick) or not acting:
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

    def _unfilled_watcher(self, tick: int) -> LastWatch | None:
        """What the lost watcher left, when its role is unfilled at ``tick`` (no holder, no
        spare able to take it), from the renewals of the team up to tick - 1; else None."""
        said: dict[str, Said | None] = {}
        for robot in self.seat.others:
            found = self.seat.renewals[robot].latest_at_or_before(tick - 1)
            said[robot] = None if found is None else Said(found[0], found[1].role)
        grace = self.seat.config.grace_ticks
        if not unfilled(WATCHER_ROLE, said, self.capabilities, tick, grace):
            return None
        return LastWatch(self.seat.station(WATCHER_ROLE), self.view.sensors.lidar_range_m)

    def _blind(self, tick: int, own: Readiness) -> bool:
        """A fault withheld its box sensing or clock of ``tick`` (a withheld pose alone is the
        tick function's to bridge)."""
        return own is Readiness.BLIND and not (self.boxes.has(tick) and self.clocks.has(tick))

    # ---- acting
    def publish_state(self, tick: int) -> None:
        if self.states_published >= tick:
            return
        # A fault withheld this tick's pose: the dead-reckoned one (what the decision will act
        # on), else the newest known stands in: the partner waits for this state and must not
        # wait for ever. pose_tick stays the newest measured pose's tick.
        found = self.poses.latest_at_or_before(tick)
        if found is None:
            self._publish_blank_state(tick)
            return
        self.states_published = tick
        pose_tick, pose_msg = found
        pose = pose_msg.pose
        if pose_tick != tick:
            pose = core.own_pose_estimate(self.config, self.memory, tick) or pose
        self.state_poses.put(tick, pose)
        held = self.held_up_to(tick - 1)
        self.announced.put(tick, held)
        stamp = tick * (1_000_000_000 // self.view.sim.control_hz)
        key = self.state_key
        self.out.put(
            key,
            m.AgentState(
                header=self.out.header(key, tick, stamp),
                robot=self.name,
                pose=pose,
                pose_tick=pose_tick,
                mode=self._mode(),
                # The perception its last decision used, not the newest that has arrived: that
                # one depends on timing, and recorded payloads must not.
                perception_tick=self.used_perception_tick,
                held_perception_tick=held.newest_tick,
                held_perception_mask=held.mask,
                scout_request=self._scout_request(),
            ),
        )

    def _publish_blank_state(self, tick: int) -> None:
        """No pose of its own has arrived since this pusher joined (all lost): the state still
        leaves, for the partner waits for it, and says so (``has_pose``), the start posture as
        a placeholder; the partner takes it as a lost state."""
        self.states_published = tick
        held = self.held_up_to(tick - 1)
        self.announced.put(tick, held)
        key = self.state_key
        stamp = tick * (1_000_000_000 // self.view.sim.control_hz)
        state = m.AgentState(
            header=self.out.header(key, tick, stamp),
            robot=self.name,
            pose=self.config.own_start(),
            pose_tick=0,
            mode=self._mode(),
            perception_tick=self.used_perception_tick,
            held_perception_tick=held.newest_tick,
            held_perception_mask=held.mask,
            has_pose=False,
        )
        self.out.put(key, state)

    def _scout_request(self) -> core.Point | None:
        """The ground its formation holds for (mode wait_scan), for the watcher to scout."""
        if self.taking is not None:
            return None
        return self.memory.formation.unscanned

    def _mode(self) -> str:
        """What its state says: taking the role over, else the formation's mode."""
        if self.taking is not None:
            return str(self.taking.mode)
        return str(self.memory.formation.mode)

    def _joined(self) -> int | None:
        """The first tick it pushes from: the tick after it docked (a takeover), else the
        first tick it handled."""
        return self.own_joined if self.own_joined is not None else self.members.joined_tick

    def held_up_to(self, tick: int) -> core.HeldPerceptions:
        """The perception ticks held up to ``tick``, since this pusher joined: the ones before
        may or may not have reached a pusher started (or restarted) late, depending on timing."""
        joined = self._joined()
        # No watcher, no spare: no perception comes any more, and the last ones it holds are
        # what the pair decides from (degraded.py): announced for as long as that lasts.
        top = tick if self.no_watcher is None else min(tick, self.views.latest_tick)
        low = max(0 if joined is None else joined, top - core.HELD_WINDOW_TICKS)
        return core.held_perceptions(t for t in range(top, low - 1, -1) if self.views.has(t))

    def inputs_of(self, tick: int) -> core.PusherInputs:
        """What this pusher knows at ``tick``, as the tick function takes it."""
        pose_msg, box_msg = self.poses.get(tick), self.boxes.get(tick)
        # Its own pose as its state of tick-1 carried it (what the partner decides from too).
        own_previous = self.state_poses.get(tick - 1)
        if own_previous is None:
            newest = self.poses.latest_at_or_before(tick - 1)
            own_previous = None if newest is None else newest[1].pose
        partner = self.partner_states.latest_at_or_before(tick - 1)
        joined = self._joined()
        assert joined is not None  # handled() came first
        return core.PusherInputs(
            tick=tick,
            own=None if pose_msg is None else pose_msg.pose,
            box=box_msg,
            own_previous=own_previous,
            partner=None if partner is None else core.TimedPose(partner[0], partner[1].pose),
            partner_gone=self.partner in self.gone,
            joined_tick=joined,
            perceptions=self.views.as_mapping(),
            own_held=self.announced.get(tick - 1) or core.NOTHING_HELD,
            partner_held=None if partner is None else _announced(partner[1]),
            partner_returns=self.members.returns.get(self.partner, 0),
            partner_new_life=self.partner_states.has(tick - 1),
            hold=self._hold(tick),
            no_watcher=self.no_watcher,
            own_states=self.own_records,
            partner_states=self.partner_records,
            peers={i: self._peer_inputs(robot, tick) for i, robot in self.peers.items()},
        )

    def _peer_inputs(self, robot: str, tick: int) -> core.PeerInputs:
        """A pusher beside this one and its partner (k > 2), read as the partner is read."""
        states = self.states_of[robot]
        found = states.latest_at_or_before(tick - 1)
        return core.PeerInputs(
            latest=None if found is None else core.TimedPose(found[0], found[1].pose),
            held=None if found is None else _announced(found[1]),
            states=PartnerRecords(states),
            gone=robot in self.gone,
        )

    def _hold(self, tick: int) -> Hold | None:
        """Whether the formation holds for another pusher role (vacancy.py; k > 2: any of
        them): vacant, or its holder awarded it and not at the box yet — its newest state since
        the award says it is taking the role over, or none has come. None while every such
        role's holder is the one of the start (claim 0): today's runs, bit for bit."""
        statuses: list[PusherRoleStatus] = []
        from_start = True
        for role in (self.other_role, *self.peer_roles.values()):
            holder = self.seat.holder(role)
            claim = self.seat.claim_of(role)
            mode = None
            if holder is not None:
                states = self.states_of.get(holder)
                found = None if states is None else states.latest_at_or_before(tick - 1)
                if found is not None and found[0] >= claim and found[1].mode != SPARE:
                    mode = found[1].mode
            statuses.append(PusherRoleStatus(role, holder, mode))
            from_start = from_start and holder is not None and claim == 0
        # Docked last tick: its state of tick-1 said it was taking the role over.
        own_mode = self.docking_mode if self.own_joined == tick else None
        if from_start and own_mode is None:
            return None
        return formation_hold(True, tuple(statuses), own_mode)

    def _view(self, p: m.Perception) -> core.PerceptionView:
        # The message's own points, as decoded: the strategy's Point is the contract's, and its
        # index is reused while they equal the last ones (agents/strategy/point_index.py).
        return core.PerceptionView(
            destination=p.destination if p.destination_valid else None,
            destination_vx_mps=p.destination_vx_mps,
            destination_vy_mps=p.destination_vy_mps,
            obstacle_points=p.obstacle_points,
            coverage=None if p.coverage is None else core.coverage_view(p.coverage),
        )

    def _take_over(self, tick: int) -> core.WheelSpeeds:
        """A tick of docking at the vacant side (takeover.py): beside the partner at the
        formation's spacing, or at the role's station with no partner; from the tick after it
        docked, a pusher from the initial formation state."""
        taking = self.taking
        assert taking is not None
        pose_msg, box_msg = self.poses.get(tick), self.boxes.get(tick)
        partner = self.partner_states.latest_at_or_before(tick - 1)
        partner_pose = None if partner is None or self.partner in self.gone else partner[1].pose
        others: list[core.Pose] = []
        for robot, states in self.states_of.items():
            found = states.latest_at_or_before(tick - 1)
            if robot != self.partner and robot not in self.gone and found is not None:
                others.append(found[1].pose)
        newest = self.views.latest()
        out = takeover_tick(
            self.take_config,
            TakeoverInputs(
                tick=tick,
                own=None if pose_msg is None else pose_msg.pose,
                fan=box_msg,
                partner=partner_pose,
                station=self.seat.station(self.role),
                obstacle_points=() if newest is None else newest.obstacle_points,
                others=tuple(others),
            ),
            taking,
        )
        stamp = tick * (1_000_000_000 // self.view.sim.control_hz)
        for note in out.events:
            self.out.event(self.keys.events(self.name), tick, stamp, note.kind, note.detail)
        self.taking = out.memory
        if out.memory.docked_tick is not None:  # a pusher from the next tick on
            self.docking_mode = str(taking.mode)  # what its state of this tick said
            self.taking, self.own_joined = None, tick + 1
            self.memory = core.initial_pusher_memory(self.config)
        return out.wheels

    def step(self, tick: int) -> None:
        clock = self.clocks.get(tick)
        assert clock is not None
        self._tell_returns(tick)
        if self.taking is not None:
            wheels = self._take_over(tick)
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
            return
        inputs = self.inputs_of(tick)
        result = core.pusher_tick(self.config, inputs, self.memory)
        self.memory = result.memory
        self.used_perception_tick = -1 if result.perception_tick is None else result.perception_tick
        stamp = tick * (1_000_000_000 // self.view.sim.control_hz)
        for event in result.events:
            self.out.event(self.keys.events(self.name), tick, stamp, event.kind, event.detail)
        key = self.command_key
        self.out.put(
            key,
            m.WheelCommand(
                header=self.out.header(key, tick, clock.sim_time_ns),
                robot=self.name,
                phi_l_radps=result.wheels.phi_l_radps,
                phi_r_radps=result.wheels.phi_r_radps,
            ),
        )


def _announced(state: m.AgentState) -> core.HeldPerceptions:
    return core.HeldPerceptions(state.held_perception_tick, state.held_perception_mask)


class OwnRecords(Mapping[int, core.StateRecord]):
    """Its own states by tick, as the strategy reads them: a view of the two buffers its
    states are kept in (the pose each carried, what each announced holding)."""

    def __init__(
        self, poses: TickBuffer[core.Pose], announced: TickBuffer[core.HeldPerceptions]
    ) -> None:
        self._poses = poses
        self._announced = announced

    def __getitem__(self, tick: int) -> core.StateRecord:
        pose, held = self._poses.get(tick), self._announced.get(tick)
        if pose is None or held is None:
            raise KeyError(tick)
        return core.StateRecord(pose, held)

    def __iter__(self) -> Iterator[int]:
        announced = self._announced
        return (t for t in sorted(self._poses.as_mapping()) if announced.has(t))

    def __len__(self) -> int:
        return sum(1 for _ in self)


class PartnerRecords(Mapping[int, core.StateRecord]):
    """The partner's states held, by tick, as the strategy reads them: a view of the buffer,
    so that what a restart clears or sets aside is gone from it too (a state without a pose
    is not in that buffer: it counts as lost)."""

    def __init__(self, states: TickBuffer[m.AgentState]) -> None:
        self._states = states

    def __getitem__(self, tick: int) -> core.StateRecord:
        state = self._states.get(tick)
        if state is None:
            raise KeyError(tick)
        return core.StateRecord(state.pose, _announced(state))

    def __iter__(self) -> Iterator[int]:
        return iter(sorted(self._states.as_mapping()))

    def __len__(self) -> int:
        return len(self._states.as_mapping())


def _initial_holder(crew: Crew, role: str) -> str:
    holder = initial_holder(crew.team, role)
    if holder is None:  # scenario_checks: every pusher role is held at the start
        raise ValueError(f"no robot holds {role} at the start")
    return holder


def _start_pose(crew: Crew, robot: str) -> core.Pose:
    start = crew.spec_of(robot)
    return core.Pose(x_m=start.x_m, y_m=start.y_m, theta_rad=start.theta_rad)


__all__ = ["Pusher"]
