"""A run sent to another machine and its files brought back: no shared filesystem needed.

A run on a cluster's worker must not rely on the driver's paths. :func:`pack` turns a RunSpec
into a parcel that carries the run's input files themselves (a scenario or fault plan given as
a file; shipped names stay names: every node has the same pushwatch), :func:`run_parcel`
runs it on the worker in a temporary directory of its own and hands back the outcome with the
recording's bytes, and :func:`land` writes the recording where the spec asked for it on the
driver and puts the driver's paths back into the report and the messages. The caller sees what
a local warm worker would have returned (:data:`~pushwatch.launch.workers.Result`).

The recording itself notes the worker-side copies' paths in its metadata (`scenario.name`,
`faults.path`) next to their full text; the payloads are those of a local run.

Every parcel carries the driver's :func:`software_stamp`; a worker whose pushwatch sources or
result-deciding libraries differ refuses the run with one line, since same seed ⇒ same result
only holds for the same code. Standard library, msgspec and pushwatch only: no Ray here, so it
is tested without a cluster.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import socket
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import msgspec

from pushwatch.launch.report import ReportError, RunReport, encode_report, last_report
from pushwatch.launch.spec import RunSpec, new_run_id
from pushwatch.launch.workers import Result, run_in_this_process

EXIT_BAD_INPUT = 2
EXIT_RECORDING_FAILED = 3
RECORDING_NAME = "recording.mcap"
# What decides a run's result besides its inputs: our sources, the physics, the numbers, the
# codec and the bus. A node that differs in one of them may not give a local run's results.
RESULT_LIBRARIES = ("pymunk", "numpy", "msgspec", "eclipse-zenoh")
SOURCE_PACKAGES = ("bus_schemas", "agents", "sim", "pushwatch")
SOURCE_SUFFIXES = (".py", ".toml", ".json")


class InputFile(msgspec.Struct, frozen=True, kw_only=True):
    """A file the run reads, carried whole: its name (the stem may name things) and bytes."""

    name: str
    data: bytes


class Parcel(msgspec.Struct, frozen=True, kw_only=True):
    spec: RunSpec  # as asked, but for the fields below
    scenario_file: InputFile | None = None  # replaces spec.scenario there
    faults_file: InputFile | None = None  # replaces spec.faults there
    stamp: dict[str, str]  # the driver's software_stamp()


class Returned(msgspec.Struct, frozen=True, kw_only=True):
    code: int | None
    stdout: str
    stderr: str
    wall_s: float
    recording: bytes | None  # the MCAP file's bytes, if the run wrote one
    workdir: str  # the worker's directory of the run: its paths, to put the driver's back
    host: str


@dataclass(frozen=True)
class Landing:
    """What the driver keeps of a packed run to land its outcome: where things are here."""

    recording: Path | None
    # Paths inside the worker's run directory (scenario/NAME, faults/NAME, the recording) and
    # what they stand for here, to put into the report and the messages instead.
    ours: dict[str, str]


@dataclass(frozen=True)
class Packed:
    parcel: bytes  # for run_parcel, on the worker
    landing: Landing  # for land, here


_PARCEL = msgspec.msgpack.Decoder(Parcel)
_RETURNED = msgspec.msgpack.Decoder(Returned)
_encode = msgspec.msgpack.Encoder().encode


# ---- the software every node must share


def _source_digest() -> str:
    digest = hashlib.sha256()
    for package in SOURCE_PACKAGES:
        module = sys.modules.get(package) or __import__(package)
        root = Path(next(iter(module.__path__)))
        for path in sorted(root.rglob("*")):
            if path.suffix in SOURCE_SUFFIXES and "__pycache__" not in path.parts:
                digest.update(f"{package}/{path.relative_to(root).as_posix()}\0".encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@functools.cache
def software_stamp() -> dict[str, str]:
    """What must be equal on the driver and every node for a run to give a local run's result."""
    stamp = {
        "python": f"{sys.version_info.major}.{sys.version_info.minor}",
        "pushwatch sources": _source_digest(),
    }
    for name in RESULT_LIBRARIES:
        try:
            stamp[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            stamp[name] = "not installed"
    return stamp


def stamp_differences(ours: dict[str, str], theirs: dict[str, str]) -> list[str]:
    return [
        f"{key} {ours.get(key, 'missing')} here, {theirs.get(key, 'missing')} on the driver"
        for key in sorted(ours.keys() | theirs.keys())
        if ours.get(key) != theirs.get(key)
    ]


# ---- the driver's side


def _file_to_ship(given: str, shipped: Path, resolve: Callable[[str], Path]) -> Path | None:
    """The file ``given`` names if it is one of the user's (not a shipped name), else None.

    An unknown name or a missing file ships nothing: the worker then reports it, with the same
    message as a local run."""
    try:
        path = resolve(given)
    except ValueError:  # ScenarioError, FaultPlanError: both ConfigError(ValueError)
        return None
    if path.resolve().parent == shipped.resolve() and given == path.stem:
        return None
    return path


def _input_file(path: Path | None) -> InputFile | None:
    if path is None:
        return None
    try:
        return InputFile(name=path.name, data=path.read_bytes())
    except OSError:
        return None  # unreadable here: the worker says so as a local run would


def pack(spec: RunSpec) -> Packed | Result:
    """The parcel for ``spec`` and what landing its outcome needs; or, for a recording that
    cannot be written here, the local run's answer (exit 2, its one line), sending nothing."""
    from bus_schemas import scenario as scenarios
    from pushwatch.faults import plan as plans
    from pushwatch.launch.launcher import recording_path
    from pushwatch.recording.destination import DestinationError, check_destination

    if spec.run_id is None:  # chosen here: the default recording's name and the keys need it
        spec = msgspec.structs.replace(spec, run_id=new_run_id())
    assert spec.run_id is not None
    destination = recording_path(spec, spec.run_id)
    ours: dict[str, str] = {}
    if destination is not None:
        try:
            check_destination(spec.recording_path or destination)
        except DestinationError as err:
            return EXIT_BAD_INPUT, "", f"pushwatch run: {err}\n", 0.0
        ours[RECORDING_NAME] = str(destination)
    files: dict[str, InputFile | None] = {"scenario": None, "faults": None}
    for field, given, shipped in (
        ("scenario", spec.scenario, scenarios.SHIPPED),
        ("faults", spec.faults, plans.SHIPPED),
    ):
        if given is None:
            continue
        files[field] = carried = _input_file(
            _file_to_ship(given, shipped.folder_path(), shipped.resolve)
        )
        if carried is not None:
            ours[f"{field}/{carried.name}"] = given
    parcel = Parcel(
        spec=spec,
        scenario_file=files["scenario"],
        faults_file=files["faults"],
        stamp=software_stamp(),
    )
    return Packed(_encode(parcel), Landing(destination, ours))


def land(returned_bytes: bytes, landing: Landing) -> Result:
    """The worker's outcome as a local run's: the recording written here, our paths back."""
    returned = _RETURNED.decode(returned_bytes)
    # Longest first, so that no path is replaced by a shorter one it starts with.
    workdir = Path(returned.workdir) if returned.workdir else None  # none: a refused run
    back = sorted(
        ((str(workdir / theirs), ours) for theirs, ours in landing.ours.items() if workdir),
        key=lambda pair: -len(pair[0]),
    )
    code, stderr = returned.code, returned.stderr
    recording_error = None
    if returned.recording is not None and landing.recording is not None:
        try:
            _write_atomically(landing.recording, returned.recording)
        except OSError as err:
            recording_error = f"{landing.recording}: cannot write it: {err.strerror or err}"
            code, stderr = EXIT_RECORDING_FAILED, f"{stderr}pushwatch run: {recording_error}\n"
    stdout = _report_with_our_paths(returned.stdout, back, recording_error)
    return code, stdout, _with_our_paths(stderr, back), returned.wall_s


def _write_atomically(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial")
    partial.write_bytes(data)
    os.replace(partial, path)


def _with_our_paths(text: str, back: list[tuple[str, str]]) -> str:
    for theirs, ours in back:
        text = text.replace(theirs, ours)
    return text


def _report_with_our_paths(
    stdout: str, back: list[tuple[str, str]], recording_error: str | None
) -> str:
    try:
        report: RunReport = last_report(stdout)
    except ReportError:
        return _with_our_paths(stdout, back)
    fields: dict[str, str | None] = {"scenario": _with_our_paths(report.scenario, back)}
    if report.recording is not None:
        fields["recording"] = _with_our_paths(report.recording, back)
    if recording_error is not None:
        fields["recording_error"] = recording_error
    lines = [line for line in stdout.splitlines() if line.strip()]
    lines[-1] = encode_report(msgspec.structs.replace(report, **fields))
    return "\n".join(lines) + "\n"


# ---- the worker's side


def run_parcel(parcel_bytes: bytes) -> bytes:
    """One parcel's run in this process (a warm worker of the cluster): its outcome, packed."""
    parcel = _PARCEL.decode(parcel_bytes)
    host = socket.gethostname()
    differences = stamp_differences(software_stamp(), parcel.stamp)
    if differences:
        message = (
            f"pushwatch on {host} is not the driver's ({'; '.join(differences)}): "
            "install the same pushwatch and libraries on every node\n"
        )
        return _encode(Returned(code=None, stdout="", stderr=message, wall_s=0.0,
                                recording=None, workdir="", host=host))  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="pushwatch-run-") as tmp:
        workdir = Path(tmp)
        spec = _spec_here(parcel, workdir)
        code, out, err, wall_s = run_in_this_process(msgspec.json.encode(spec))
        recorded = workdir / RECORDING_NAME
        recording = recorded.read_bytes() if spec.record and recorded.is_file() else None
    returned = Returned(
        code=code, stdout=out, stderr=err, wall_s=wall_s, recording=recording,
        workdir=str(workdir), host=host,
    )  # fmt: skip
    return _encode(returned)


def _spec_here(parcel: Parcel, workdir: Path) -> RunSpec:
    """The parcel's spec with its files in ``workdir``: inputs written, the recording's path."""
    fields: dict[str, str] = {}
    for field, carried in (("scenario", parcel.scenario_file), ("faults", parcel.faults_file)):
        if carried is not None:
            path = workdir / field / carried.name
            path.parent.mkdir()
            path.write_bytes(carried.data)
            fields[field] = str(path)
    if parcel.spec.record:
        fields["recording_path"] = str(workdir / RECORDING_NAME)
    return msgspec.structs.replace(parcel.spec, **fields)
