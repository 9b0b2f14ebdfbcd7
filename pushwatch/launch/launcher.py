"""`pushwatch run`: one run of a scenario as separate OS processes over an embedded Zenoh router.

The launcher works from a :class:`~pushwatch.launch.spec.RunSpec` (the command line's arguments
made one value) and ends with a :class:`~pushwatch.launch.report.RunReport`. It hosts the router,
starts the simulator and one agent per robot of the scenario's team as fresh interpreters (never
forked after a Zenoh session exists), shows progress, and stops everything at the end or on
Ctrl-C. Children run in
their own sessions so the terminal's Ctrl-C reaches only the launcher, which then stops them in
order; each child also exits by itself if the launcher dies.

The recording is not the run: a recorder that stops before the run ends (a write failed, e.g. a
full disk; it says why on ``events/recorder``) leaves the run going on, and the report says that
the recording failed and why (``recording_error``); `pushwatch run` then exits 3
(:data:`EXIT_RECORDING_FAILED`), whatever the verdict. A recording path no recorder could write
is refused before anything starts (exit 2).

A process that ends when no plan said so (killed from outside, crashed) is the restart policy's
(``--restart``, ``launch/restart_policy.py``): an agent is started again as a planned restart
starts it, or the run ends there with exit 1 and a reason naming the process and how it ended.
Either way the report lists the exit (``unplanned_exits``) and says how far the simulation got
(``sim_time_s``, from the last clock tick the launcher heard). Ctrl-C ends the run with 130.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

import msgspec

from agents.strategy.pusher_tick import STALLED_EVENT
from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import LAUNCHER, VIEW, RunKeys, team_of_key
from bus_schemas.scenario import Scenario, ScenarioError, load
from pushwatch.bus.zenoh_bus import Bus, BusConfig, BusError, open_bus, open_router, open_shared
from pushwatch.launch.process_faults import ProcessFaultExecutor
from pushwatch.launch.progress import ProgressView
from pushwatch.launch.report import RunReport, Stall, TeamReport, UnplannedExit, encode_report
from pushwatch.launch.restart_policy import GiveUp, agents_of, describe, restart_argv
from pushwatch.launch.spec import RunSpec, RunSpecError, add_arguments, from_args, new_run_id
from pushwatch.launch.supervision import Supervisor
from pushwatch.nodes.recorder import EXIT_RECORDING_FAILED, FAILED_EVENT, RECORDER
from pushwatch.recording.destination import DestinationError, check_destination

M = TypeVar("M", bound=m.Message)

CHILD_EXIT_GRACE_S = 5.0
KILL_GRACE_S = 2.0
EXIT_DELIVERED = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
# 128 + N when a signal N stopped the launcher (130: Ctrl-C), as a shell reports it
# EXIT_RECORDING_FAILED = 3 (from the recorder): the run's recording stopped before its end


def free_loopback_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"tcp/127.0.0.1:{port}"


def _port_taken(port: int) -> str | None:
    """Why the view could not listen on 127.0.0.1:``port``, or None: refused before the run
    starts, rather than a view that ends at its start and takes the run with it."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server will
        try:
            s.bind(("127.0.0.1", port))
        except OSError as err:
            return f"cannot listen on 127.0.0.1:{port}: {err.strerror or err}"
    return None


@dataclass
class Child:
    name: str
    popen: subprocess.Popen[bytes]
    started_s: float = field(default_factory=time.monotonic)
    peak_rss_mb: float | None = None
    cpu_s: float | None = None

    @property
    def returncode(self) -> int | None:
        return self.popen.returncode

    def poll(self) -> int | None:
        """Reap with wait4, so the child's peak memory is known once it has exited."""
        if self.popen.returncode is not None:
            return self.popen.returncode
        pid, status, usage = os.wait4(self.popen.pid, os.WNOHANG)
        if pid == 0:
            return None
        self.popen.returncode = os.waitstatus_to_exitcode(status)
        self.peak_rss_mb = usage.ru_maxrss / 1024.0  # Linux reports KiB
        self.cpu_s = usage.ru_utime + usage.ru_stime
        return self.popen.returncode

    def wait(self, deadline: float) -> None:
        while self.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)


@dataclass
class Team:
    """The child processes of one run, started and stopped together.

    ``children`` are the current ones; a child killed by a fault plan moves to ``retired``
    (its end is planned, not a failure), and a restart starts its command again.
    """

    children: list[Child] = field(default_factory=list)
    retired: list[Child] = field(default_factory=list)
    argv: dict[str, list[str]] = field(default_factory=dict)
    frozen: set[str] = field(default_factory=set)
    program: list[str] = field(default_factory=lambda: [sys.executable, "-m", "pushwatch"])

    def start(self, name: str, argv: list[str]) -> None:
        self.argv.setdefault(name, argv)
        cmd = [*self.program, *argv, "--parent-pid", str(os.getpid())]
        popen = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=sys.stderr.fileno(),  # stdout is ours: the JSON summary must be its last line
            start_new_session=True,
        )
        self.children.append(Child(name, popen))

    def child(self, name: str) -> Child | None:
        return next((c for c in self.children if c.name == name), None)

    def kill(self, name: str) -> None:
        """SIGKILL, as a crash: no clean-up, the liveliness token goes with the connection."""
        child = self.child(name)
        if child is None:
            return
        self.resume(name)
        if child.poll() is None:
            child.popen.kill()
        child.wait(time.monotonic() + KILL_GRACE_S)
        self.children.remove(child)
        self.retired.append(child)

    def retire(self, child: Child) -> None:
        """A child whose end is no end of the run (the recorder): out of the team, figures kept."""
        if child in self.children:
            self.children.remove(child)
            self.retired.append(child)

    def restart(self, name: str, first_tick: int) -> None:
        if self.child(name) is None:
            running = {c.name for c in self.children}
            agents = agents_of(self.argv)
            self.start(name, restart_argv(self.argv[name], name, first_tick, running, agents))

    def freeze(self, name: str) -> None:
        child = self.child(name)
        if child is not None and child.poll() is None:
            child.popen.send_signal(signal.SIGSTOP)
            self.frozen.add(name)
            _wait_stopped(child.popen.pid)

    def resume(self, name: str) -> None:
        child = self.child(name)
        if child is not None and name in self.frozen:
            self.frozen.discard(name)
            if child.poll() is None:
                child.popen.send_signal(signal.SIGCONT)

    def exited(self) -> list[Child]:
        return [c for c in self.children if c.poll() is not None]

    def stop(self, grace_s: float = CHILD_EXIT_GRACE_S) -> None:
        """Wait for a clean exit, then SIGTERM, then SIGKILL: no child outlives the launcher."""
        for name in list(self.frozen):
            self.resume(name)  # a stopped process would not even see its SIGTERM
        deadline = time.monotonic() + grace_s
        for child in self.children:
            child.wait(deadline)
        for child in self.children:
            if child.poll() is None:
                child.popen.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + KILL_GRACE_S
        for child in self.children:
            child.wait(deadline)
            if child.poll() is None:
                child.popen.kill()
                child.wait(time.monotonic() + KILL_GRACE_S)

    async def finish(self, grace_s: float) -> None:
        self.stop(grace_s)

    def pids(self) -> dict[str, int]:
        return {c.name: c.popen.pid for c in self.children}

    def peak_rss_mb(self) -> dict[str, float | None]:
        """Per process name, the highest of its lives."""
        return self._over_lives(lambda c: c.peak_rss_mb, max)

    def cpu_s(self) -> dict[str, float | None]:
        """Per process name, the CPU time of all its lives."""
        return self._over_lives(lambda c: c.cpu_s, sum)

    def _over_lives(
        self, value: Callable[[Child], float | None], combine: Callable[[list[float]], float]
    ) -> dict[str, float | None]:
        known: dict[str, list[float]] = {}
        for c in [*self.retired, *self.children]:
            v = value(c)
            known.setdefault(c.name, [])
            if v is not None:
                known[c.name].append(v)
        return {name: combine(vs) if vs else None for name, vs in known.items()}


def _wait_stopped(pid: int, timeout_s: float = 1.0) -> None:
    """Until the kernel reports the process stopped (state T), so nothing more leaves it."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat", "rb") as f:
                state = f.read().rsplit(b")", 1)[1].split()[0]
        except (OSError, IndexError):
            return
        if state in (b"T", b"t"):
            return
        time.sleep(0.001)


@dataclass
class Monitor:
    """What the launcher itself watches on the bus: progress and the simulator's verdict."""

    keys: RunKeys
    view: ProgressView
    robots: tuple[str, ...]  # the scenario's team: whose states the progress view shows
    summary: m.RunSummary | None = None
    # A run of several teams: each robot's team's keys, and each team's summary as heard.
    robot_keys: dict[str, RunKeys] = field(default_factory=dict)
    team_summaries: dict[str, m.RunSummary] = field(default_factory=dict)
    done: asyncio.Event = field(default_factory=asyncio.Event)
    first_tick_at: float | None = None
    summary_at: float | None = None
    rejected: dict[str, int] = field(default_factory=dict)  # inbound messages refused, per process
    recording_failed: str | None = None  # why, as the recorder said on events/recorder
    last_clock: bytes | None = None  # the newest clock tick heard, decoded only when asked
    supervisor: Supervisor | None = None  # notes when a restarted agent speaks again
    lockstep: bool = False  # the simulator waits for every agent: its clock stops at a death
    stall: Stall | None = None  # the earliest formation_stalled event heard

    def on_clock(self, _key: str, payload: bytes) -> None:
        self.last_clock = payload  # every tick: keep it cheap

    def clock(self) -> m.ClockTick | None:
        return None if self.last_clock is None else _decoded(m.ClockTick, self.last_clock)

    def sim_time_s(self) -> float:
        """The simulated time the run has reached: that of the newest clock tick heard."""
        clock = self.clock()
        return 0.0 if clock is None else clock.sim_time_ns / 1e9

    def tick(self) -> int:
        clock = self.clock()
        return 0 if clock is None else clock.header.tick

    def on_command(self, key: str, payload: bytes) -> None:
        """A restarted agent's first command (numbered from 0 again) is its rejoining."""
        robot = key.split("/")[-2]
        if self.supervisor is None or not self.supervisor.awaiting(robot):
            return
        cmd = _decoded(m.WheelCommand, payload)
        if cmd is not None and cmd.header.seq == 0:
            self.supervisor.rejoined(robot, time.monotonic())

    def on_truth(self, _key: str, payload: bytes) -> None:
        truth = _decoded(m.GroundTruth, payload)
        if truth is not None:
            self.view.update_truth(
                truth.sim_time_ns / 1e9, truth.distance_to_goal_m, truth.deviation_m
            )

    def on_state(self, _key: str, payload: bytes) -> None:
        state = _decoded(m.AgentState, payload)
        if state is not None:
            self.view.update_mode(state.robot, state.mode)

    def on_event(self, key: str, payload: bytes) -> None:
        event = _decoded(m.Event, payload)
        if event is None or event.source != key.rsplit("/", 1)[-1]:
            return
        if event.kind == "run_started" and self.first_tick_at is None:
            self.first_tick_at = time.monotonic()
        elif event.kind == "rejected_messages" and event.detail.isdigit():
            self.rejected[event.source] = int(event.detail)
        elif event.kind == FAILED_EVENT and event.source == RECORDER:
            self.recording_failed = event.detail
        elif event.kind == STALLED_EVENT:
            self.on_stall(event)

    def on_stall(self, event: m.Event) -> None:
        """Keep the earliest stall (both pushers send one, usually at the same tick)."""
        at_s = event.header.stamp_ns / 1e9
        if self.stall is None or at_s < self.stall.sim_time_s:
            self.stall = Stall(pusher=event.source, sim_time_s=at_s, reason=event.detail)

    def on_summary(self, _key: str, payload: bytes) -> None:
        summary = _decoded(m.RunSummary, payload)
        if summary is None or self.summary is not None:
            return
        self.summary = summary
        self.summary_at = time.monotonic()
        self.done.set()

    def on_team_summary(self, key: str, payload: bytes) -> None:
        summary = _decoded(m.RunSummary, payload)
        team = team_of_key(key.removeprefix(self.keys.prefix + "/"))[0]
        if summary is not None and team:
            self.team_summaries.setdefault(team, summary)

    def keys_of(self, robot: str) -> RunKeys:
        """The keys of ``robot``'s team (the run's, for the one team)."""
        return self.robot_keys.get(robot, self.keys)

    def wire(self, bus: Bus) -> None:
        for team in {keys.prefix: keys for keys in self.robot_keys.values()}.values():
            bus.subscribe(team.summary, self.on_team_summary)  # before the run's: it comes first
        bus.subscribe(self.keys.summary, self.on_summary)
        bus.subscribe(self.keys.clock, self.on_clock)
        bus.subscribe(self.keys.all_events, self.on_event)
        if self.view.enabled:  # only a person watching needs per-tick updates
            bus.subscribe(self.keys.truth, self.on_truth)
            for robot in self.robots:
                bus.subscribe(self.keys_of(robot).state(robot), self.on_state)


def _decoded(kind: type[M], payload: bytes) -> M | None:
    """The launcher watches the bus too: what does not decode is ignored, never a traceback."""
    try:
        return codec.decode(kind, payload)
    except codec.DecodeError:
        return None


@dataclass(frozen=True)
class Launch:
    """A spec with nothing left open: the run this launcher starts.

    ``spec`` is what was asked for, its fault plan as a path the children can read; the run
    id, the router's endpoint and the recording are the spec's where it names them, else the
    launcher's choice.
    """

    spec: RunSpec
    run_id: str
    endpoint: str
    recording: Path | None
    robots: tuple[str, ...]  # the scenario's team: one agent per robot, in its order
    # Each robot's team, in a run of several teams (a scenario's ``[[teams]]``); else empty.
    teams: dict[str, str] = field(default_factory=dict)

    def robot_keys(self) -> dict[str, RunKeys]:
        """Each robot's team's keys, in a run of several teams; else empty."""
        return {robot: RunKeys(self.run_id, team) for robot, team in self.teams.items()}


def prepare(spec: RunSpec, scenario: Scenario) -> Launch:
    """``scenario`` is the spec's, loaded: its team is the run's agents (every team's, team
    after team, in a scenario of several)."""
    run_id = spec.run_id or new_run_id()
    endpoint = spec.listen or free_loopback_endpoint()
    robots = tuple(robot.id for robot in scenario.world_team())
    teams = {
        robot.id: world.name
        for world in scenario.team_worlds()
        if world.name
        for robot in world.scenario.team
    }
    return Launch(spec, run_id, endpoint, recording_path(spec, run_id), robots, teams)


def with_fault_plan_checked(spec: RunSpec, scenario: Scenario | None = None) -> RunSpec:
    """The spec with its plan as an absolute path; FaultPlanError if the plan cannot be run
    (in ``scenario``, if given: its push rules must fit the scenario's box and length, as the
    simulator will check before tick 0)."""
    if spec.faults is None:
        return spec
    from pushwatch.faults.plan import load, plan_pushes_checked, resolve

    plan = load(spec.faults)
    if scenario is not None:
        plan_pushes_checked(plan, scenario, spec.faults)
    return msgspec.structs.replace(spec, faults=str(resolve(spec.faults).resolve()))


def process_fault_executor(
    spec: RunSpec, team: Members, keys: RunKeys
) -> ProcessFaultExecutor | None:
    """The plan's kill/freeze steps, carried out on the team when the simulator says so."""
    if spec.faults is None:
        return None
    from pushwatch.faults.plan import load

    plan = load(spec.faults)
    return ProcessFaultExecutor(plan, team, keys) if plan.process_rules else None


def recording_path(spec: RunSpec, run_id: str) -> Path | None:
    if not spec.record:
        return None
    if spec.recording_path is not None:
        return Path(spec.recording_path)
    return Path("runs") / f"{Path(spec.scenario).stem}-{run_id}.mcap"


def child_commands(launch: Launch, sim_endpoint: str) -> dict[str, list[str]]:
    """The argv of every child (after ``pushwatch``), in the order they start.

    The one place they are written: a child is a fresh interpreter and learns the run from its
    command line. ``sim_endpoint`` is where the simulator's own router listens.
    """
    spec = launch.spec
    # Clients of routers: the embedded one (recorder, launcher) and the simulator's (agents).
    # Peer mode (direct links) was ~10 % faster than one router but twice left a lockstep run
    # waiting for ever on a loaded machine; it stays available by hand (`--mode peer`).
    faults: list[str] = []
    if spec.faults is not None:  # every process but the recorder: it records what was really sent
        faults = ["--faults", spec.faults, "--fault-seed", str(spec.seed)]
        faults += ["--fault-clock", spec.clock]
    cmds: dict[str, list[str]] = {}
    if launch.recording is not None:
        meta = ["--meta", f"seed={spec.seed}", "--meta", f"clock={spec.clock}"]
        if spec.faults is not None:
            meta += ["--faults", spec.faults]
        cmds["recorder"] = [
            "record",
            str(launch.recording),
            *_bus(launch.run_id, launch.endpoint),
            "--scenario",
            spec.scenario,
            *meta,
        ]
    if spec.view_port is not None:
        cmds[VIEW] = ["view", *_bus(launch.run_id, launch.endpoint), "--port", str(spec.view_port)]
    sim = [
        "sim",
        spec.scenario,
        *_bus(launch.run_id, launch.endpoint),
        *faults,
        "--seed",
        str(spec.seed),
        "--clock",
        spec.clock,
        "--rate",
        str(float(spec.rate)),
    ]
    if launch.recording is not None:
        sim += ["--wait-for", "recorder"]  # nothing is published before the recorder listens
    if spec.view_port is not None:
        sim += ["--wait-for", VIEW]  # nor before the view does: the world is published once
    sim += ["--wait-for", LAUNCHER]  # nor before the launcher does: it reports the run's start
    for name in spec.wait_for:
        sim += ["--wait-for", name]
    # The simulator is a router too and the agents are its clients: every tick's sensors and
    # commands cross one link instead of two (sim -> router -> agent), and the launcher's
    # router no longer wakes for them. The recorder and the launcher stay on the launcher's
    # router, which the simulator's links to.
    sim += ["--mode", "router", "--listen", sim_endpoint]
    cmds["sim"] = sim
    agent = [*_bus(launch.run_id, sim_endpoint), *faults]
    agent += ["--connect-timeout-s", "60"]  # the simulator's router may not be up yet
    for robot in launch.robots:
        cmds[robot] = ["agent", robot, spec.scenario, *agent]
    return cmds


def _bus(run_id: str, connect: str) -> list[str]:
    return ["--run-id", run_id, "--connect", connect]


@dataclass
class Outcome:
    summary: m.RunSummary | None
    reason: str
    wall_s: float
    startup_s: float | None
    stepping_s: float | None  # tick 0 to the verdict: the wall time the simulation itself took
    peak_rss_mb: dict[str, float | None]
    cpu_s: dict[str, float | None]
    rejected: dict[str, int]
    recording_error: str | None = None  # why the recording stopped before the run's end
    sim_time_s: float = 0.0  # the newest clock tick the launcher heard (without a verdict)
    unplanned: list[UnplannedExit] = field(default_factory=list)
    stopped_by: int | None = None  # the signal that stopped the launcher before a verdict
    stall: Stall | None = None  # the formation stopped for good: when and why
    team_summaries: dict[str, m.RunSummary] = field(default_factory=dict)  # by team, if several


class Member(Protocol):
    """A node of the run, as the launcher sees it: a child process or a composed node."""

    name: str

    @property
    def returncode(self) -> int | None: ...

    def poll(self) -> int | None: ...


class Members(Protocol):
    """The nodes of one run (``Team`` for processes, ``composed.NodeTeam`` for one process)."""

    @property
    def children(self) -> Sequence[Member]: ...

    @property
    def retired(self) -> Sequence[Member]: ...

    def start(self, name: str, argv: list[str]) -> None: ...
    def kill(self, name: str) -> None: ...
    def restart(self, name: str, first_tick: int) -> None: ...
    def freeze(self, name: str) -> None: ...
    def resume(self, name: str) -> None: ...
    def retire(self, child: Any) -> None: ...
    def exited(self) -> Sequence[Member]: ...
    async def finish(self, grace_s: float) -> None: ...
    def peak_rss_mb(self) -> dict[str, float | None]: ...
    def cpu_s(self) -> dict[str, float | None]: ...


async def supervise(launch: Launch, scenario: Scenario) -> Outcome:
    """The run in processes: children of a router in this process (see :func:`run`)."""
    loop = asyncio.get_running_loop()
    with open_bus(BusConfig(connect=(launch.endpoint,)), loop) as bus:
        return await _supervise(launch, scenario, bus, Team())


async def supervise_composed(launch: Launch, scenario: Scenario) -> Outcome:
    """The run composed: every node in this process, on one router session on the endpoint."""
    from pushwatch.launch.composed import NodeTeam

    loop = asyncio.get_running_loop()
    with open_shared(BusConfig(mode="router", listen=(launch.endpoint,))) as shared:
        gc.collect()
        gc.freeze()  # as process.run does in each node's own process: see there
        try:
            with shared.bus(loop) as bus:
                return await _supervise(launch, scenario, bus, NodeTeam(shared))
        finally:
            gc.unfreeze()  # a warm worker runs again: this run's objects must not stay frozen


async def _supervise(launch: Launch, scenario: Scenario, bus: Bus, team: Members) -> Outcome:
    keys = RunKeys(launch.run_id)
    loop = asyncio.get_running_loop()
    view = ProgressView(
        scenario.name,
        enabled=launch.spec.progress and sys.stderr.isatty(),
        limit_s=scenario.sim.max_time_s,
    )
    stopped_by: list[signal.Signals] = []  # Ctrl-C (SIGINT) or SIGTERM to the launcher
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stopped_by.append, sig)
    started = time.monotonic()
    monitor = Monitor(
        keys, view, launch.robots, supervisor=Supervisor(launch.spec.restart, agents=launch.robots),
        lockstep=launch.spec.clock == "lockstep", robot_keys=launch.robot_keys(),
    )  # fmt: skip
    monitor.wire(bus)
    executor = process_fault_executor(launch.spec, team, keys)
    if executor is not None:
        executor.wire(bus)
    # Last, once it listens: the simulator waits for this token before tick 0, so the launcher
    # hears the run from its start (routers open in 2 ms; the first events came too early).
    bus.declare_alive(keys.alive(LAUNCHER))
    try:
        for name, argv in child_commands(launch, free_loopback_endpoint()).items():
            team.start(name, argv)
        with view:
            reason = await _wait_for_end(monitor, team, stopped_by, bus)
        if monitor.summary is not None:
            await _children_exit(team, CHILD_EXIT_GRACE_S)
    finally:
        await team.finish(CHILD_EXIT_GRACE_S if monitor.summary else 0.5)
    recorder = next((c for c in [*team.children, *team.retired] if c.name == RECORDER), None)
    recording_error = _recording_error(recorder, monitor)
    wall_s = time.monotonic() - started
    startup_s = None if monitor.first_tick_at is None else monitor.first_tick_at - started
    stepping_s = None
    if monitor.first_tick_at is not None and monitor.summary_at is not None:
        stepping_s = monitor.summary_at - monitor.first_tick_at
    rss = team.peak_rss_mb()
    cpu = team.cpu_s()
    rejected = dict(sorted(monitor.rejected.items()))
    if monitor.summary is not None:
        rejected["sim"] = monitor.summary.rejected_messages
    assert monitor.supervisor is not None
    return Outcome(
        monitor.summary, reason, wall_s, startup_s, stepping_s, rss, cpu, rejected,
        recording_error, sim_time_s=monitor.sim_time_s(), unplanned=monitor.supervisor.exits(),
        stopped_by=stopped_by[0] if monitor.summary is None and stopped_by else None,
        stall=monitor.stall, team_summaries=monitor.team_summaries,
    )  # fmt: skip


def _recording_error(recorder: Member | None, monitor: Monitor) -> str | None:
    """Why the recording failed, or None: the recorder's own word, else what its exit says.

    A recorder that exited 0 finished its file (the run ended, or it was stopped, by the
    launcher's SIGTERM); any other end left the file unfinished or short."""
    if recorder is None:
        return None
    code = recorder.poll()
    if code == 0 and monitor.recording_failed is None:
        return None
    if monitor.recording_failed is not None:
        why = monitor.recording_failed
    elif code is not None and code < 0:
        why = f"the recorder was killed by {signal.Signals(-code).name}"
    else:
        why = f"the recorder exited with code {code}"
    return f"{why}; the file is readable up to its last complete chunk (`pushwatch recover`)"


async def _children_exit(team: Members, grace_s: float) -> None:
    """Let the children finish while the loop runs: their last events still reach us."""
    deadline = time.monotonic() + grace_s
    while len(team.exited()) < len(team.children) and time.monotonic() < deadline:
        await asyncio.sleep(0.05)
    await asyncio.sleep(0.05)  # the last batch handed over by Zenoh's thread


async def _wait_for_end(
    monitor: Monitor, team: Members, stopped_by: list[signal.Signals], bus: Bus
) -> str:
    while True:
        if monitor.done.is_set():
            return "finished"
        if stopped_by:
            return "interrupted" if stopped_by[0] == signal.SIGINT else "terminated by SIGTERM"
        dead = list(team.exited())
        for child in [c for c in dead if c.name == RECORDER]:
            team.retire(child)  # the run goes on without its recording (see _recording_error)
            dead.remove(child)
        for child in dead:
            given_up = await _unplanned_exit(child, monitor, team, bus)
            if given_up is not None:
                await asyncio.sleep(0.5)  # a summary may still be in flight
                if not monitor.done.is_set():
                    return _settled(given_up, child, monitor)
                assert monitor.supervisor is not None
                monitor.supervisor.forget_last()  # the run was over: that exit was its end
                return "finished"
        await asyncio.sleep(0.05)


def _settled(given_up: str, child: Member, monitor: Monitor) -> str:
    """The run ends at this exit. In lockstep the simulator waited for the dead process, so
    the clock stopped where it died; the tick the launcher had heard when it saw the exit may
    lag that under load: the exit is booked again at the clock heard since."""
    supervisor = monitor.supervisor
    assert supervisor is not None and child.returncode is not None
    if not monitor.lockstep:
        return given_up
    seen = supervisor.forget_last()
    decision = supervisor.on_exit(child.name, child.returncode, seen, monitor.sim_time_s())
    return decision.reason if isinstance(decision, GiveUp) else given_up


async def _unplanned_exit(child: Member, monitor: Monitor, team: Members, bus: Bus) -> str | None:
    """A process ended that no plan ended: restart it (None) or the reason the run ends."""
    supervisor = monitor.supervisor
    assert supervisor is not None and child.returncode is not None
    decision = supervisor.on_exit(
        child.name, child.returncode, time.monotonic(), monitor.sim_time_s()
    )
    if isinstance(decision, GiveUp):
        return decision.reason
    said = describe(supervisor.entries[-1].exit)
    print(f"pushwatch run: {said}; starting it again", file=sys.stderr)
    team.retire(child)
    if not any(e.exit.process == child.name for e in supervisor.entries[:-1]):
        bus.subscribe(monitor.keys_of(child.name).command(child.name), monitor.on_command)
    await asyncio.sleep(decision.delay_s)
    if not monitor.done.is_set():
        # As a planned restart: the same command with --first-tick, the tick the run is at
        # (if the simulator goes on meanwhile, the agent joins the newest tick it sees).
        team.restart(child.name, first_tick=monitor.tick())
    return None


def report_of(outcome: Outcome, launch: Launch) -> RunReport:
    """The run's figures: the simulator's verdict, if it gave one, and the launcher's own."""
    spec = launch.spec
    # Start-up (interpreters, imports, Zenoh sessions) is reported on its own; the real-time
    # factor is that of the simulation itself, sim seconds per wall second of stepping.
    no_verdict = RunReport(
        success=False,
        reason=outcome.reason,
        sim_time_s=outcome.sim_time_s,
        wall_time_s=outcome.wall_s,
        final_distance_m=None,
        mean_deviation_m=None,
        max_deviation_m=None,
        obstacle_collisions=0,
        wheel_limit_violations=0,
        seed=spec.seed,
        clock=spec.clock,
        scenario=spec.scenario,
        ticks=None,
        deterministic=None,
        run_id=launch.run_id,
        real_time_factor=None,
        ticks_per_s=None,
        stepping_s=outcome.stepping_s,
        startup_s=outcome.startup_s,
        peak_rss_mb=outcome.peak_rss_mb,
        cpu_s=outcome.cpu_s,
        rejected_messages=outcome.rejected,
        recording=None if launch.recording is None else str(launch.recording),
        recording_error=outcome.recording_error,
        unplanned_exits=outcome.unplanned,
        stall=outcome.stall,
    )
    summary = outcome.summary
    if summary is None:
        return no_verdict
    stepping = outcome.stepping_s
    return msgspec.structs.replace(
        no_verdict,
        success=summary.success,
        reason=summary.reason,
        sim_time_s=summary.sim_time_s,
        final_distance_m=summary.final_distance_m,
        mean_deviation_m=summary.mean_deviation_m,
        max_deviation_m=summary.max_deviation_m,
        obstacle_collisions=summary.obstacle_collisions,
        wheel_limit_violations=summary.wheel_limit_violations,
        seed=summary.seed,
        clock=summary.clock,
        scenario=summary.scenario,
        ticks=summary.ticks,
        deterministic=summary.deterministic,
        real_time_factor=summary.sim_time_s / stepping if stepping else None,
        ticks_per_s=summary.ticks / stepping if stepping else None,
        min_clearance_m=summary.min_clearance_m,
        max_drive_without_box_m=summary.max_drive_without_box_m,
        teams=[
            team_report(name, outcome.team_summaries[name])
            for name in dict.fromkeys(launch.teams.values())
            if name in outcome.team_summaries
        ],
    )


def team_report(team: str, summary: m.RunSummary) -> TeamReport:
    """A team's summary (its own key, a run of several teams) as the report's entry."""
    return TeamReport(
        team=team,
        success=summary.success,
        reason=summary.reason,
        sim_time_s=summary.sim_time_s,
        final_distance_m=summary.final_distance_m,
        mean_deviation_m=summary.mean_deviation_m,
        max_deviation_m=summary.max_deviation_m,
        min_clearance_m=summary.min_clearance_m,
        collisions=summary.obstacle_collisions,
        wheel_limit_violations=summary.wheel_limit_violations,
    )


def main(args: argparse.Namespace) -> int:
    try:
        spec = from_args(args)
    except RunSpecError as err:
        print(f"pushwatch run: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return run(spec)


def run(spec: RunSpec) -> int:
    """One run, in this process as the launcher: 0 delivered, 1 failed, 2 bad input, 3 the
    recording failed (whatever the verdict: the report says both)."""
    code, report = execute(spec)
    if report is None:
        return code
    ProgressView.print_summary(report, json_on_stdout=spec.json_report)
    if spec.json_report:
        print(encode_report(report), flush=True)
    return code


def execute(spec: RunSpec) -> tuple[int, RunReport | None]:
    """One run, its exit code and its report, printing nothing but a bad input's one line on
    stderr (then the report is None). Warm workers call this run after run."""
    from pushwatch.faults.plan import FaultPlanError

    try:
        scenario = load(spec.scenario)
        spec = with_fault_plan_checked(spec, scenario)
    except (ScenarioError, FaultPlanError) as err:
        print(f"pushwatch run: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT, None
    launch = prepare(spec, scenario)
    if spec.view_port:
        problem = _port_taken(spec.view_port)
        if problem is not None:
            print(f"pushwatch run: --view {spec.view_port}: {problem}", file=sys.stderr)
            return EXIT_BAD_INPUT, None
    if launch.recording is not None:
        try:
            check_destination(spec.recording_path or launch.recording)  # as given: "dir/" too
        except DestinationError as err:
            print(f"pushwatch run: {err}", file=sys.stderr)
            return EXIT_BAD_INPUT, None
    try:
        if spec.placement == "composed":
            outcome = asyncio.run(supervise_composed(launch, scenario))
        else:
            with open_router([launch.endpoint]):
                outcome = asyncio.run(supervise(launch, scenario))
    except BusError as err:
        print(f"pushwatch run: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT, None
    report = report_of(outcome, launch)
    if report.recording_error is not None:
        return EXIT_RECORDING_FAILED, report
    if outcome.stopped_by is not None:
        return 128 + outcome.stopped_by, report  # 130 after Ctrl-C, as a shell would say
    return (EXIT_DELIVERED if report.success else EXIT_FAILED), report


__all__ = ["Launch", "add_arguments", "child_commands", "main", "report_of", "run"]
