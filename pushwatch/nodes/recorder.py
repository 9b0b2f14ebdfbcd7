"""The recorder process: every message under the run's prefix, as received, into one MCAP file.

``log_time`` is the receive time (wall clock, ns), ``publish_time`` the sender's header stamp
(simulation time). Payloads are written byte for byte. Bursts are written on the bulk
subscription's own thread, as soon as they are taken from Zenoh (no hop to the event loop);
the writer is not thread-safe, so every use of it holds :attr:`Recorder.lock`.

On SIGINT/SIGTERM, or once the run's summary has arrived, the file is finished (summary and
indexes). After a SIGKILL it is readable up to its last complete chunk (at most ~1 s is lost)
and ``pushwatch recover`` rebuilds the indexes.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import importlib.metadata
import platform
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import msgspec

from bus_schemas.files import ConfigError
from bus_schemas.keys import RunKeys
from bus_schemas.messages import Count
from pushwatch.bus import process
from pushwatch.recording.mcap_writer import RecordingWriter
from pushwatch.viz.scene import SceneStream, scene_topic
from pushwatch.viz.scene_schema import SCENE_SCHEMA_NAME, scene_schema_bytes

RECORDER = "recorder"
CHUNK_TIMER_S = 0.5
LINGER_AFTER_SUMMARY_S = 0.5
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


def publish_time_ns(payload: bytes) -> int:
    """The sender's stamp, or 0 for a payload that is not one of ours (still recorded as is)."""
    try:
        return _DECODE_STAMP(payload).header.stamp_ns
    except _DecodeError:
        return 0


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
    closed: bool = False
    # on_batch may run on another thread than the loop: then summary_seen is set through it
    loop: asyncio.AbstractEventLoop | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)  # held for every writer call

    def on_batch(self, batch: list[tuple[str, bytes]]) -> None:
        """Record a burst as received now (any thread). The hot path: the stamp is decoded
        inline and only the few keys that the scene or the end of the run depend on get a
        second look."""
        with self.lock:
            if not self.closed:
                self._write_batch(batch)

    def _write_batch(self, batch: list[tuple[str, bytes]]) -> None:
        now = time.time_ns()
        write = self.writer.write
        decode, decode_error = _DECODE_STAMP, _DecodeError
        special = self._special_keys()
        for key, payload in batch:
            try:
                stamp = decode(payload).header.stamp_ns
            except decode_error:
                stamp = 0
            write(key, payload, log_time_ns=now, publish_time_ns=stamp)
            if key in special:
                if self.scene is not None:
                    self.write_scene(key, payload, now)
                if key == self.summary_key:
                    self._summary_arrived()
        self.received += len(batch)

    def _summary_arrived(self) -> None:
        if self.loop is None:
            self.summary_seen.set()
            return
        with contextlib.suppress(RuntimeError):  # the loop is closed: nobody is waiting
            self.loop.call_soon_threadsafe(self.summary_seen.set)

    def _special_keys(self) -> frozenset[str]:
        if self.scene is None:
            return frozenset((self.summary_key,))
        return self.scene.keys | {self.summary_key}

    # --- derived channel: /foxglove/scene (pushwatch/viz/scene.py), after GroundTruth
    def write_scene(self, key: str, payload: bytes, now_ns: int) -> None:
        """Write the SceneUpdate that ``key``/``payload`` completes, if any (same log time).

        The view must never cost the recording: if building it fails, it is switched off.
        """
        assert self.scene is not None
        try:
            scene = self.scene.feed(key, payload)
            if scene is None:
                return
            if not self.writer.has_channel(scene_topic):
                self.writer.add_channel(
                    scene_topic, schema_name=SCENE_SCHEMA_NAME, schema_data=scene_schema_bytes()
                )
        except Exception as err:  # a bug in the view: keep recording the bus without it
            self.scene = None
            print(
                f"pushwatch record: warning: no Foxglove scene from now on: {err}", file=sys.stderr
            )
            return
        stamp = self.scene.last_stamp_ns
        self.writer.write(scene_topic, scene, log_time_ns=now_ns, publish_time_ns=stamp)

    async def close_idle_chunks(self) -> None:
        while True:
            await asyncio.sleep(CHUNK_TIMER_S)
            with self.lock:
                if not self.closed:
                    self.writer.close_chunk_if_older(time.time_ns())

    def close(self) -> None:
        """No more writes: whatever arrives from now on is dropped (the file is finished next)."""
        with self.lock:
            self.closed = True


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


def _read_scenario(name_or_path: str) -> str:
    from bus_schemas.scenario import ScenarioError, resolve

    try:
        return resolve(name_or_path).read_text()
    except (ScenarioError, OSError) as err:
        return f"# unreadable: {err}"


async def serve(args: argparse.Namespace, opener: process.BusOpener = process.own_bus) -> None:
    keys = RunKeys(args.run_id)
    loop = asyncio.get_running_loop()
    path = Path(args.output)
    # The bus first: an unreachable router must not leave an empty file behind.
    with (
        opener(args, loop) as bus,
        path.open("wb") as stream,
        RecordingWriter(stream, metadata=run_metadata(args)) as writer,
    ):
        recorder = Recorder(writer, keys.summary, scene=SceneStream(keys), loop=loop)
        for expr in args.keys or ["**"]:
            bus.subscribe_bulk(f"{keys.prefix}/{expr}", recorder.on_batch)
        bus.declare_alive(keys.alive(RECORDER))  # only now: the sim waits for this
        timer = asyncio.ensure_future(recorder.close_idle_chunks())
        try:
            await recorder.summary_seen.wait()
            await asyncio.sleep(LINGER_AFTER_SUMMARY_S)
        finally:
            timer.cancel()
            recorder.close()  # the file is finished next: later arrivals are not ours


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("output", metavar="FILE.mcap")
    process.add_bus_options(parser)
    parser.add_argument(
        "--keys", action="append", metavar="EXPR",
        help="key expression under the run prefix to record (repeatable; default **)",
    )  # fmt: skip
    parser.add_argument("--scenario", help="scenario name or file, stored in the metadata")
    parser.add_argument("--meta", action="append", metavar="NAME=VALUE", help="extra run metadata")


def body(args: argparse.Namespace, opener: process.BusOpener = process.own_bus) -> process.Body:
    """The recorder's life for these arguments; ConfigError (one line) if they are unusable."""
    if args.faults:
        from pushwatch.faults.plan import load

        load(args.faults)  # a plan recorded as metadata must be one that loads
    try:
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"cannot create {args.output}: {err.strerror}") from None
    return lambda: serve(args, opener)


def main(args: argparse.Namespace) -> int:
    try:
        life = body(args)
    except ConfigError as err:
        print(f"pushwatch record: {err}", file=sys.stderr)
        return 2
    return process.run(life, args.parent_pid)
