"""The recorder process: every message under the run's prefix, as received, into one MCAP file.

Topics are the keys relative to the run's prefix (``/sim/clock``: one Foxglove layout fits
every run; the run id is in the metadata). ``log_time`` is on the simulation clock, laid on the
wall clock at the run's start, so that a lockstep run plays at 1× simulated time; ``publish_time``
is the wall time the recorder received the message (:mod:`pushwatch.recording.log_time` says
how and why). Payloads are written byte for byte. Bursts are written on the bulk
subscription's own thread, as soon as they are taken from Zenoh (no hop to the event loop);
the writer is not thread-safe, so every use of it holds :attr:`Recorder.lock`.

The recording ends, always with one line on stderr saying why, and the exit code:

- **0**, the file finished (summary and indexes): the run's summary has arrived, or SIGINT /
  SIGTERM, or the launcher is gone;
- **1**, the file finished, but the run was lost: the simulator (once seen) or the router has
  been gone for ``--lost-timeout-s`` (default 10 s, see :data:`DEFAULT_LOST_TIMEOUT_S`);
- **2**, bad input (an unusable path, a fault plan that does not load, an unreachable router):
  nothing was recorded;
- **3**, a write failed (a full disk, an I/O error): recording stopped at the first failure,
  the file is left unfinished, readable up to its last complete chunk, and ``pushwatch
  recover`` rebuilds it. The recorder says so on ``events/recorder`` (kind
  ``recording_failed``) before it exits, so that the launcher's report gives the reason.

After a SIGKILL the file is readable up to its last complete chunk (at most ~1 s is lost) and
``pushwatch recover`` rebuilds the indexes.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import errno
import importlib.metadata
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import msgspec

from bus_schemas.files import ConfigError
from bus_schemas.keys import LAUNCHER, SIMULATOR, VIEW, WATCHER, RunKeys
from bus_schemas.messages import ClockTick, Count
from pushwatch.bus import process
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.zenoh_bus import Bus
from pushwatch.recording.destination import DestinationError, check_destination
from pushwatch.recording.log_time import TIME_METADATA, SimLogClock
from pushwatch.recording.mcap_writer import RecordingWriter, WriterBroken
from pushwatch.viz.scene import SceneStream, scene_topic, team_scene_topic
from pushwatch.viz.scene_schema import SCENE_SCHEMA_NAME, scene_schema_bytes

RECORDER = "recorder"
CHUNK_TIMER_S = 0.5
# After the run's summary the recorder waits for the others to leave — their last events (fault
# counts, rejections) come after the summary — and for its own queue to be written; at most
# this long (a process that never leaves, or one of another run's tools on the same prefix).
LINGER_AFTER_SUMMARY_S = 0.5
PRESENCE_POLL_S = 0.5  # how often the recorder looks whether the router and the simulator are there
ROUTER_EXPLAINS_S = 2 * PRESENCE_POLL_S  # how long before the router is seen gone its loss shows
# How long the simulator (once seen) or the router may be gone before the recording ends. It must
# outlast a link blip: another process's token vanishes for everyone whose link to the router is
# down, and comes back only once both links are up again. After a 3 s outage of the router Zenoh's
# client reconnects on its retry schedule (1 s, then doubling up to 4 s: tries at 1, 3, 7 s), so
# the token is back ~7 s after it vanished (measured: a router down 3.0 s, the token gone 7.0 s).
# 10 s leaves 3 s for a loaded machine on top; a dead simulator still ends the recording within
# 10.5 s. A deployment with a longer retry period or blips sets --lost-timeout-s.
DEFAULT_LOST_TIMEOUT_S = 10.0
FAILED_EVENT = "recording_failed"  # the Event kind on events/recorder when a write failed
EVENT_FLUSH_S = 0.2  # for that event to leave before the session closes

EXIT_FINISHED = 0
EXIT_RUN_LOST = 1
EXIT_BAD_INPUT = 2
EXIT_RECORDING_FAILED = 3
PACKAGES = ("pushwatch", "eclipse-zenoh", "pymunk", "msgspec", "mcap", "numpy")


class _Stamp(msgspec.Struct):
    stamp_ns: Count = 0


class _Stamped(msgspec.Struct):
    """Only the header's stamp of any message: every other field is skipped, not decoded
    (decoding the whole Header would build its strings and match the sender's pattern, which
    costs more than the rest of recording a message)."""

    header: _Stamp


_DECODE_STAMP = msgspec.json.Decoder(_Stamped).decode
_DecodeError = msgspec.DecodeError
_DECODE_CLOCK = msgspec.json.Decoder(ClockTick).decode


def header_stamp_ns(payload: bytes) -> int | None:
    """The sender's stamp, or None for a payload that is not one of ours (still recorded)."""
    try:
        return _DECODE_STAMP(payload).header.stamp_ns
    except _DecodeError:
        return None


def software_metadata() -> dict[str, str]:
    info = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in PACKAGES:
        try:
            info[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            info[name] = "not installed"
    info["git_revision"] = _git_revision()
    return info


def _git_revision() -> str:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "-C", str(here), "describe", "--always", "--dirty", "--abbrev=12"],
            capture_output=True, text=True, timeout=5, check=False,
        )  # fmt: skip
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return out.stdout.strip() or "unknown"


@dataclass
class Recorder:
    writer: RecordingWriter
    summary_key: str
    received: int = 0
    summary_seen: asyncio.Event = field(default_factory=asyncio.Event)
    scene: SceneStream | None = None  # the derived Foxglove 3D view; None: not written
    # A run of several teams: the other teams' views, each on its own topic (``scene`` is
    # the first team's); a view that fails is dropped alone.
    more_scenes: list[SceneStream] = field(default_factory=list)
    closed: bool = False
    # on_batch may run on another thread than the loop: then the events are set through it
    loop: asyncio.AbstractEventLoop | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)  # held for every writer call
    # The error that stopped the recording (a write the file refused), and its event.
    failure: BaseException | None = None
    failed: asyncio.Event = field(default_factory=asyncio.Event)
    # Log time on the simulation clock. Its metadata record goes out as soon as its origin is
    # known (so a killed recorder's file has it too), again if a clock tick tells the run's
    # clock mode only later (a later record of the same name wins).
    clock_key: str | None = None
    clock_mode: str = ""  # "lockstep" / "realtime", from the run's metadata or a clock tick
    log_clock: SimLogClock = field(default_factory=SimLogClock)
    time_written: bool = False

    def on_batch(self, batch: list[tuple[str, bytes]]) -> None:
        """Record a burst as received now (any thread). The hot path: the stamp is decoded
        inline and only the few keys that the scene or the end of the run depend on get a
        second look. A write that fails stops the recording (:meth:`_fail`), never the bus."""
        with self.lock:
            if not self.closed:
                try:
                    self._write_batch(batch)
                except Exception as err:  # the file takes no more: ENOSPC, EIO, ...
                    self._fail(err)

    def _write_batch(self, batch: list[tuple[str, bytes]]) -> None:
        wall = time.time_ns()
        write = self.writer.write
        decode, decode_error = _DECODE_STAMP, _DecodeError
        log_time = self.log_clock.log_time
        special = self._special_keys()
        for key, payload in batch:
            try:
                stamp: int | None = decode(payload).header.stamp_ns
            except decode_error:
                stamp = None
            now = log_time(stamp, wall)
            write(key, payload, log_time_ns=now, publish_time_ns=wall)
            if key in special:
                for scene in self.scenes():
                    if key in scene.keys:
                        self.write_scene(key, payload, now, wall, scene)
                if key == self.summary_key:
                    self._notify(self.summary_seen)
                elif key == self.clock_key:
                    self._learn_clock_mode(payload)
        self.received += len(batch)
        if not self.time_written and self.log_clock.origin_ns is not None:
            self._write_time()

    def _learn_clock_mode(self, clock_tick: bytes) -> None:
        try:
            self.clock_mode = _DECODE_CLOCK(clock_tick).clock
        except _DecodeError:
            return  # not a clock tick after all: wait for one
        if self.time_written:
            self._write_time()

    def _write_time(self) -> None:
        """The log time's metadata record: its clock, its origin, the run's clock mode."""
        self.writer.add_metadata(TIME_METADATA, self.log_clock.metadata(self.clock_mode))
        self.time_written = True

    def _fail(self, err: BaseException) -> None:
        """Under the lock: nothing more is written (the writer refuses it anyway), and the loop
        learns that the recording has failed."""
        self.failure = err.cause if isinstance(err, WriterBroken) else err
        self.closed = True
        self._notify(self.failed)

    def _notify(self, event: asyncio.Event) -> None:
        if self.loop is None:
            event.set()
            return
        with contextlib.suppress(RuntimeError):  # the loop is closed: nobody is waiting
            self.loop.call_soon_threadsafe(event.set)

    def _special_keys(self) -> frozenset[str]:
        keys = {self.summary_key}
        if self.clock_key is not None and not self.clock_mode:
            keys.add(self.clock_key)
        for scene in self.scenes():
            keys |= scene.keys
        return frozenset(keys)

    def scenes(self) -> list[SceneStream]:
        """Every derived view still written: the run's (or first team's), then each team's."""
        return [s for s in (self.scene, *self.more_scenes) if s is not None]

    # --- derived channel: /foxglove/scene (pushwatch/viz/scene.py), after GroundTruth
    def write_scene(
        self, key: str, payload: bytes, now_ns: int, wall_ns: int, stream: SceneStream
    ) -> None:
        """Write the SceneUpdates of ``stream`` that ``key``/``payload`` completes, if any
        (same log time ``now_ns`` and receive time ``wall_ns`` as the message that completed
        them), on the stream's topic.

        The view must never cost the recording: if building it fails, it is switched off. A
        write that fails is the recording's failure, not the view's: it is raised.
        """
        topic = stream.topic
        try:
            scenes = stream.feed(key, payload)
            if scenes and not self.writer.has_channel(topic):
                self.writer.add_channel(
                    topic, schema_name=SCENE_SCHEMA_NAME, schema_data=scene_schema_bytes()
                )
        except (OSError, WriterBroken):
            raise
        except Exception as err:  # a bug in the view: keep recording the bus without it
            if stream is self.scene:
                self.scene = None
            else:
                self.more_scenes.remove(stream)
            print(
                f"pushwatch record: warning: no Foxglove scene on {topic} from now on: {err}",
                file=sys.stderr,
            )
            return
        for scene in scenes:
            self.writer.write(topic, scene.payload, log_time_ns=now_ns, publish_time_ns=wall_ns)

    async def close_idle_chunks(self) -> None:
        """Every :data:`CHUNK_TIMER_S` of wall time, write out a chunk that was already open at
        the last look: what a SIGKILL can cost stays under 2 × CHUNK_TIMER_S of wall time (or a
        full chunk), however fast log time runs (a lockstep run's simulation clock at RTF 50
        spans a chunk's second of log time in 20 ms; a slowed realtime one may take longer)."""
        seen: int | None = None
        while True:
            await asyncio.sleep(CHUNK_TIMER_S)
            with self.lock:
                if not self.closed:
                    try:
                        self.writer.close_chunk_if_open(seen)
                        seen = self.writer.open_chunk
                    except Exception as err:
                        self._fail(err)

    def close(self) -> None:
        """No more writes: whatever arrives from now on is dropped (the file is finished next)."""
        with self.lock:
            self.closed = True

    def finish(self) -> BaseException | None:
        """No more writes, and the file's summary and indexes, unless a write failed before
        (then the file stays as it is: unfinished, what ``recover`` reads). Returns the
        failure, if any, this one included."""
        with self.lock:
            self.closed = True
            if self.failure is None:
                try:
                    self.writer.finish()
                except Exception as err:
                    self._fail(err)
            return self.failure


@dataclass
class Presence:
    """Is the run still there? The simulator's liveliness token and the session's router.

    Each counts as gone only once it has been there (the recorder may start long before the
    simulator), and comes back when it reappears: a blip shorter than ``timeout_s`` ends
    nothing. :meth:`lost` says why the recording should end, once either has been gone that
    long (the router first: when it goes, the simulator's token goes with it).
    """

    timeout_s: float
    sim_gone_since: float | None = None
    router_gone_since: float | None = None
    sim_seen: bool = False
    router_seen: bool = False

    def on_sim(self, alive: bool, now: float) -> None:
        if alive:
            self.sim_seen, self.sim_gone_since = True, None
        elif self.sim_seen and self.sim_gone_since is None:
            self.sim_gone_since = now

    def on_routers(self, count: int, now: float) -> None:
        if count > 0:
            self.router_seen, self.router_gone_since = True, None
        elif self.router_seen and self.router_gone_since is None:
            self.router_gone_since = now

    def lost(self, now: float) -> str | None:
        router, sim = self.router_gone_since, self.sim_gone_since
        if router is not None and sim is not None and sim >= router - ROUTER_EXPLAINS_S:
            # The token's loss comes by callback at once, the router's is seen at the next poll:
            # a token lost just before the router was seen gone went with the router.
            router = min(router, sim)
            sim = None
        if router is not None and now - router >= self.timeout_s:
            return f"the router has been unreachable for {now - router:.1f} s"
        if sim is not None and now - sim >= self.timeout_s:
            return f"the simulator has been gone for {now - sim:.1f} s, with no run summary"
        return None


POLL_AFTER_SUMMARY_S = 0.005


@dataclass
class Others:
    """The other processes of the run that hold a liveliness token: not this one, not a
    launcher (it stays until its children, this one included, have ended), and not a view (it
    publishes nothing, and stays a little for its viewers)."""

    own_key: str
    alive: set[str] = field(default_factory=set)

    def on_alive(self, key: str, up: bool) -> None:
        if key == self.own_key or key.rsplit("/", 1)[-1] in (LAUNCHER, VIEW):
            return
        if up:
            self.alive.add(key)
        else:
            self.alive.discard(key)


@dataclass
class Ending:
    """Why the recording ends: the first reason given wins."""

    reason: str | None = None
    code: int = EXIT_FINISHED
    event: asyncio.Event = field(default_factory=asyncio.Event)

    def end(self, reason: str, code: int) -> None:
        if self.reason is None:
            self.reason, self.code = reason, code
        self.event.set()


@dataclass
class Result:
    """What ``pushwatch record`` prints on stderr (one line) and exits with."""

    code: int = EXIT_FINISHED
    line: str | None = None


def describe_failure(err: BaseException) -> str:
    """A failed write in a few words: ``No space left on device (ENOSPC)``."""
    if isinstance(err, OSError) and err.errno is not None:
        name = errno.errorcode.get(err.errno, str(err.errno))
        return f"{err.strerror or err} ({name})"
    return f"{type(err).__name__}: {err}"


def run_metadata(args: argparse.Namespace) -> dict[str, dict[str, str]]:
    meta = {"software": software_metadata()}
    run = {"run_id": args.run_id, "keys": " ".join(args.keys or ["**"])}
    for item in args.meta or []:
        name, _, value = item.partition("=")
        run[name] = value
    meta["run"] = run
    if args.scenario:
        meta["scenario"] = {"name": args.scenario, "toml": _read_scenario(args.scenario)}
    if args.faults:
        from pushwatch.faults.plan import resolve

        meta["faults"] = {"path": args.faults, "toml": resolve(args.faults).read_text()}
    return meta


def _meta_value(args: argparse.Namespace, name: str) -> str:
    """The value of ``--meta NAME=VALUE`` (the last one given), or ""."""
    values = [v for n, _, v in (item.partition("=") for item in args.meta or []) if n == name]
    return values[-1] if values else ""


def _scene_streams(keys: RunKeys, args: argparse.Namespace) -> list[SceneStream]:
    """The derived scene of the run: of its scenario's team, if the recorder was told the
    scenario (the launcher tells it), else of the table-form team's ids. A run of several
    teams has one per team, of the team's keys, on ``/foxglove/team/<name>/scene``."""
    if not args.scenario:
        return [SceneStream(keys)]
    from bus_schemas.scenario import ScenarioError, load
    from bus_schemas.team import formation_team, initial_watcher, robot_ids

    try:
        worlds = load(args.scenario).team_worlds()
        streams = []
        for world in worlds:
            team = world.scenario.team
            own = keys if not world.name else RunKeys(keys.run_id, world.name)
            topic = scene_topic if not world.name else team_scene_topic(world.name)
            streams.append(
                SceneStream(
                    own,
                    watcher=initial_watcher(team) or WATCHER,
                    topic=topic,
                    pushers=formation_team(team),
                    robots=robot_ids(team),
                )
            )
    except (ScenarioError, ValueError):
        return [SceneStream(keys)]  # the recording still goes on; the metadata says why not
    return streams


def _read_scenario(name_or_path: str) -> str:
    from bus_schemas.scenario import ScenarioError, resolve

    try:
        return resolve(name_or_path).read_text()
    except (ScenarioError, OSError) as err:
        return f"# unreadable: {err}"


def _open_recording(path: Path, args: argparse.Namespace) -> tuple[IO[bytes], RecordingWriter]:
    stream = path.open("wb")
    try:
        return stream, RecordingWriter(stream, metadata=run_metadata(args))
    except BaseException:
        with contextlib.suppress(OSError):
            stream.close()
        raise


async def serve(
    args: argparse.Namespace,
    result: Result,
    opener: process.BusOpener = process.own_bus,
    *,
    own_signals: bool = True,
) -> None:
    """Record until the run ends (:class:`Ending`), then finish the file and fill ``result``.

    ``own_signals``: the recorder is a process of its own and its line names the signal that
    stopped it; a node of a composed run leaves the signals to its launcher."""
    # process.run installs its own SIGINT/SIGTERM handlers when its tasks first run; ours,
    # below, replace them so that the line can name the signal. (Should they ever come later,
    # a signal still stops the process through process.run and the line says "stopped".)
    await asyncio.sleep(0)
    keys = RunKeys(args.run_id)
    loop = asyncio.get_running_loop()
    path = Path(args.output)
    # The bus first: an unreachable router must not leave an empty file behind.
    with opener(args, loop) as bus:
        try:
            stream, writer = _open_recording(path, args)
        except (OSError, WriterBroken) as err:
            cause = err.cause if isinstance(err, WriterBroken) else err
            why = describe_failure(cause)
            result.code = EXIT_RECORDING_FAILED
            result.line = f"{path}: recording failed before it started: {why}"
            await _say_failed(bus, keys, why)
            return
        scenes = _scene_streams(keys, args)
        recorder = Recorder(
            writer,
            keys.summary,
            scene=scenes[0],
            more_scenes=scenes[1:],
            loop=loop,
            clock_key=keys.clock,
            clock_mode=_meta_value(args, "clock"),
        )
        ending = Ending()
        failure: BaseException | None = None
        try:
            await _record(bus, keys, args, recorder, ending, own_signals)
        finally:
            failure = recorder.finish()
            try:
                stream.close()
            except OSError as err:  # the buffer's last bytes did not fit either
                failure = failure or err
            result.code, result.line = _outcome(path, recorder, ending, failure, args)
        if failure is not None:
            await _say_failed(bus, keys, describe_failure(failure))


async def _record(
    bus: Bus,
    keys: RunKeys,
    args: argparse.Namespace,
    recorder: Recorder,
    ending: Ending,
    own_signals: bool,
) -> None:
    loop = asyncio.get_running_loop()
    presence = Presence(args.lost_timeout_s)
    bus.watch_alive(keys.alive(SIMULATOR), lambda _key, up: presence.on_sim(up, time.monotonic()))
    others = Others(keys.alive(RECORDER))
    bus.watch_alive(keys.all_alive, others.on_alive)
    for expr in args.keys or ["**"]:
        bus.subscribe_bulk(f"{keys.prefix}/{expr}", recorder.on_batch)
    bus.declare_alive(keys.alive(RECORDER))  # only now: the sim waits for this
    for sig in (signal.SIGINT, signal.SIGTERM) if own_signals else ():
        loop.add_signal_handler(sig, ending.end, f"stopped by {sig.name}", EXIT_FINISHED)

    async def until_summary() -> None:
        await recorder.summary_seen.wait()
        deadline = loop.time() + LINGER_AFTER_SUMMARY_S
        # Everyone else gone: what they sent before their token vanished is on its way or in
        # the queue; once the bus says it has all been handed on, it is written.
        while others.alive and loop.time() < deadline:
            await asyncio.sleep(POLL_AFTER_SUMMARY_S)
        await bus.drained(max(0.0, deadline - loop.time()))
        ending.end("the run ended", EXIT_FINISHED)

    async def until_failed() -> None:
        await recorder.failed.wait()
        ending.end("a write failed", EXIT_RECORDING_FAILED)

    async def until_lost() -> None:
        while True:
            now = time.monotonic()
            presence.on_routers(bus.router_count(), now)
            why = presence.lost(now)
            if why is not None:
                ending.end(why, EXIT_RUN_LOST)
                return
            await asyncio.sleep(PRESENCE_POLL_S)

    tasks = [
        asyncio.ensure_future(job)
        for job in (recorder.close_idle_chunks(), until_summary(), until_failed(), until_lost())
    ]
    try:
        await ending.event.wait()
    finally:
        for task in tasks:
            task.cancel()


def _outcome(
    path: Path,
    recorder: Recorder,
    ending: Ending,
    failure: BaseException | None,
    args: argparse.Namespace,
) -> tuple[int, str]:
    if failure is not None:
        return EXIT_RECORDING_FAILED, (
            f"{path}: recording failed: {describe_failure(failure)}; "
            "the file is readable up to its last complete chunk "
            f"(`pushwatch recover {path}` rebuilds it)"
        )
    reason, code = ending.reason, ending.code
    if recorder.summary_seen.is_set():
        reason, code = "the run ended", EXIT_FINISHED
    elif reason is None:  # cancelled from outside: process.run saw its launcher go, or a signal
        gone = args.parent_pid is not None and os.getppid() != args.parent_pid
        reason = "the launcher is gone" if gone else "stopped"
    count = recorder.writer.message_count
    return code, f"{path}: finished, {count} message{'' if count == 1 else 's'}; {reason}"


async def _say_failed(bus: Bus, keys: RunKeys, why: str) -> None:
    """Tell the launcher why (best effort: an ACL may not let the recorder publish)."""
    with contextlib.suppress(Exception):
        Outbox(bus, RECORDER).event(keys.events(RECORDER), 0, 0, FAILED_EVENT, why)
        await asyncio.sleep(EVENT_FLUSH_S)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("output", metavar="FILE.mcap")
    process.add_bus_options(parser)
    parser.add_argument(
        "--keys", action="append", metavar="EXPR",
        help="key expression under the run prefix to record (repeatable; default **)",
    )  # fmt: skip
    parser.add_argument("--scenario", help="scenario name or file, stored in the metadata")
    parser.add_argument("--meta", action="append", metavar="NAME=VALUE", help="extra run metadata")
    parser.add_argument(
        "--lost-timeout-s", type=process.positive_seconds, default=DEFAULT_LOST_TIMEOUT_S,
        metavar="S",
        help="end the recording (exit 1) once the simulator, after it was seen, or the router "
        f"has been gone this long (default {DEFAULT_LOST_TIMEOUT_S:g}: longer than a link blip "
        "and Zenoh's reconnect)",
    )  # fmt: skip


def body(args: argparse.Namespace, opener: process.BusOpener = process.own_bus) -> process.Body:
    """The recorder's life as a node of a composed run, ending with its exit code; ConfigError
    (one line) if its arguments are unusable. Its own process runs :func:`main` instead."""
    if args.faults:
        from pushwatch.faults.plan import load

        load(args.faults)  # a plan recorded as metadata must be one that loads
    try:
        check_destination(args.output)
    except DestinationError as err:
        raise ConfigError(str(err)) from None

    async def life() -> int:
        result = Result()
        await serve(args, result, opener, own_signals=False)
        if result.line is not None:
            print(f"pushwatch record: {result.line}", file=sys.stderr)
        return result.code

    return life


def main(args: argparse.Namespace) -> int:
    if args.faults:
        from pushwatch.faults.plan import FaultPlanError, load

        try:
            load(args.faults)  # a plan recorded as metadata must be one that loads
        except FaultPlanError as err:
            print(f"pushwatch record: {err}", file=sys.stderr)
            return EXIT_BAD_INPUT
    try:
        check_destination(args.output)
    except DestinationError as err:
        print(f"pushwatch record: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    result = Result()
    code = process.run(lambda: serve(args, result), args.parent_pid)
    if code != 0:  # the bus could not be opened (one line already), or an interrupt
        return code
    if result.line is not None:
        print(f"pushwatch record: {result.line}", file=sys.stderr)
    return result.code
