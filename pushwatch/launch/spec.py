"""What one `pushwatch run` is, as a value: the :class:`RunSpec`, from the command line and back.

The launcher works from a RunSpec. The sweep, the tests and the benchmarks build one and turn it
into the argv of a `pushwatch run` child with :func:`command`, instead of writing argv strings.
:func:`from_args` is the one way from the `run` sub-command's arguments to a spec, :func:`to_argv`
the one way back: parsing ``to_argv(spec)`` with the real command line gives ``spec`` again.

A spec says what was asked for; what it leaves open (``run_id``, ``listen``, the recording's
path) the launcher chooses when the run starts. Standard library and msgspec only: importing it
starts no bus.
"""

from __future__ import annotations

import argparse
import secrets
import sys
import time
from typing import Literal, get_args

import msgspec

from bus_schemas.keys import check_chunk
from pushwatch.argtypes import key_chunk, port_number, positive_number
from pushwatch.launch.restart_policy import (
    DEFAULT_POLICY,
    LIMITS,
    RESTART_POLICIES,
    RestartPolicy,
)

Clock = Literal["lockstep", "realtime"]
CLOCKS: tuple[Clock, ...] = get_args(Clock)
# processes: one OS process per node (the default, and what deploy/ does); composed: the same
# nodes in this one process over one shared Zenoh session (launch/composed.py), for speed.
Placement = Literal["processes", "composed"]
PLACEMENTS: tuple[Placement, ...] = get_args(Placement)
VIEW_PORT = 8765  # `--view` with no port: Foxglove's usual one


class RunSpecError(ValueError):
    """A value no run can have; the message names the field and says what is expected."""


class RunSpec(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Everything one run of `pushwatch run` is. Values are checked when the spec is made."""

    scenario: str  # a shipped scenario's name (`pushwatch scenarios`) or a TOML file
    seed: int = 0  # the simulator's noise and the fault plan's draws
    clock: Clock = "lockstep"
    placement: Placement = "processes"
    rate: float = 1.0  # realtime pace: sim seconds per wall second (a ratio, no unit)
    faults: str | None = None  # fault plan injected into the run: a shipped plan's name or TOML
    record: bool = True  # start the recorder
    recording_path: str | None = None  # with ``record``; None: runs/<scenario stem>-<run id>.mcap
    run_id: str | None = None  # key prefix pushwatch/<run-id>/; None: the launcher makes one
    listen: str | None = None  # the launcher's router endpoint; None: a free loopback port
    progress: bool = True  # the live display (on stderr, when it is a terminal)
    json_report: bool = False  # the RunReport as one JSON line, the last of stdout
    # Processes outside the run (a viewer, a recorder or tool on another host) that must hold
    # their liveliness token under the run's prefix before tick 0 is published.
    wait_for: tuple[str, ...] = ()
    # Serve the run live to Foxglove (`pushwatch view`, a node of the run) on this port of
    # 127.0.0.1; None: no view.
    view_port: int | None = None
    # An agent that ends unplanned (killed from outside, crashed): started again, or the run
    # ends there (launch/restart_policy.py).
    restart: RestartPolicy = DEFAULT_POLICY

    def __post_init__(self) -> None:
        problem = _problem(self)
        if problem is not None:
            raise RunSpecError(f"run spec: {problem}")


def _problem(spec: RunSpec) -> str | None:
    for name in ("scenario", "faults", "recording_path", "run_id", "listen"):
        value = getattr(spec, name)
        if value is None and name != "scenario":
            continue
        if not isinstance(value, str) or not value or "\0" in value:
            return f"{name} must be a non-empty string without NUL, got {value!r}"
    if spec.scenario.startswith("-"):  # argv would read it as an option
        return (
            f"scenario {spec.scenario!r} starts with '-' (for such a file write ./{spec.scenario})"
        )
    if not isinstance(spec.seed, int) or isinstance(spec.seed, bool):
        return f"seed must be a whole number, got {spec.seed!r}"
    if spec.clock not in CLOCKS:
        return f"clock must be one of {', '.join(CLOCKS)}, got {spec.clock!r}"
    for name in spec.wait_for:
        try:
            check_chunk(name)
        except ValueError as err:
            return f"wait_for: {name!r}: {err}"
    port = spec.view_port
    if port is not None and (isinstance(port, bool) or not isinstance(port, int)):
        return f"view_port must be a port number, got {port!r}"
    if port is not None and not 0 <= port <= 65535:
        return f"view_port must be 0-65535, got {port}"
    if spec.placement not in PLACEMENTS:
        return f"placement must be one of {', '.join(PLACEMENTS)}, got {spec.placement!r}"
    if spec.restart not in RESTART_POLICIES:
        return f"restart must be one of {', '.join(RESTART_POLICIES)}, got {spec.restart!r}"
    rate = spec.rate
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not rate > 0:
        return f"rate must be a number > 0 (sim seconds per wall second), got {rate!r}"
    for name in ("record", "progress", "json_report"):
        if not isinstance(getattr(spec, name), bool):
            return f"{name} must be true or false, got {getattr(spec, name)!r}"
    if not spec.record and spec.recording_path is not None:
        return f"recording_path {spec.recording_path!r} given, but record is off"
    if spec.run_id is not None:
        try:
            check_chunk(spec.run_id)
        except ValueError as err:
            return f"run_id: {err}"
    return None


def new_run_id() -> str:
    return f"run-{time.strftime('%Y%m%d-%H%M%S')}-{secrets.token_hex(3)}"


# ---- the command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `run` sub-command's arguments; :func:`from_args` makes them a RunSpec."""
    parser.add_argument("scenario", help="scenario name (see `pushwatch scenarios`) or TOML file")
    parser.add_argument("--clock", choices=CLOCKS, default="lockstep")
    parser.add_argument(
        "--placement",
        choices=PLACEMENTS,
        default="processes",
        help="processes: one OS process per node (default); composed: every node in this "
        "process over one shared Zenoh session, same keys and bytes, for speed",
    )
    parser.add_argument(
        "--rate", type=positive_number, default=1.0, help="realtime: sim seconds per wall second"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--json", action="store_true", help="print the summary as one JSON line last"
    )
    parser.add_argument(
        "--run-id", type=key_chunk, help="key prefix pushwatch/<run-id>/ (default: generated)"
    )
    parser.add_argument(
        "--listen", metavar="ENDPOINT", help="router endpoint (default: a free loopback port)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no live progress display")
    parser.add_argument(
        "--wait-for",
        action="append",
        default=[],
        type=key_chunk,
        metavar="PROCESS",
        help="before tick 0, also wait for PROCESS's liveliness token under the run's prefix "
        "(alive/PROCESS): a tool attached from outside sees the whole run (repeatable)",
    )
    parser.add_argument(
        "--faults", metavar="PLAN", help="fault plan (name or TOML file) injected into the run"
    )
    parser.add_argument(
        "--view",
        nargs="?",
        const=VIEW_PORT,
        type=port_number,
        metavar="PORT",
        help=f"serve the run live to Foxglove at ws://localhost:PORT (default {VIEW_PORT})",
    )
    parser.add_argument(
        "--restart",
        choices=RESTART_POLICIES,
        default=DEFAULT_POLICY,
        help="an agent that ends unplanned (killed from outside, crashed): on-failure (default) "
        "starts it again and it rejoins the run, as systemd's Restart=on-failure would (at most "
        f"{LIMITS.burst} restarts per agent within {LIMITS.interval_s:g} s; the report lists "
        "each exit); never: the run ends there, exit 1, naming the process and the signal. "
        "Default on-failure: the team stops safely while an agent is gone and goes on when it "
        "is back, as a deployment does; never shows a failure as it happens",
    )
    rec = parser.add_mutually_exclusive_group()
    rec.add_argument(
        "--record",
        metavar="FILE.mcap",
        help="record every message of the run here (default: runs/<scenario>-<run-id>.mcap)",
    )
    rec.add_argument("--no-record", action="store_true", help="do not start the recorder")


def from_args(args: argparse.Namespace) -> RunSpec:
    """The `run` sub-command's parsed arguments as a spec; an empty value counts as not given."""
    return RunSpec(
        scenario=args.scenario,
        seed=args.seed,
        clock=args.clock,
        placement=args.placement,
        rate=args.rate,
        faults=args.faults or None,
        record=not args.no_record,
        recording_path=args.record or None,
        run_id=args.run_id or None,
        listen=args.listen or None,
        progress=not args.no_progress,
        json_report=args.json,
        wait_for=tuple(args.wait_for),
        view_port=args.view,
        restart=args.restart,
    )


def to_argv(spec: RunSpec) -> list[str]:
    """The argv of `pushwatch run` for this spec, from ``run`` on.

    Options take their value after ``=``, so that a value starting with '-' stays a value.
    """
    argv = ["run", spec.scenario, f"--seed={spec.seed}", f"--clock={spec.clock}"]
    argv.append(f"--rate={float(spec.rate)!r}")
    if spec.placement != "processes":
        argv.append(f"--placement={spec.placement}")
    if spec.faults is not None:
        argv.append(f"--faults={spec.faults}")
    if spec.run_id is not None:
        argv.append(f"--run-id={spec.run_id}")
    if spec.listen is not None:
        argv.append(f"--listen={spec.listen}")
    if not spec.record:
        argv.append("--no-record")
    elif spec.recording_path is not None:
        argv.append(f"--record={spec.recording_path}")
    if not spec.progress:
        argv.append("--no-progress")
    if spec.json_report:
        argv.append("--json")
    argv += [f"--wait-for={name}" for name in spec.wait_for]
    if spec.view_port is not None:
        argv.append(f"--view={spec.view_port}")
    if spec.restart != DEFAULT_POLICY:
        argv.append(f"--restart={spec.restart}")
    return argv


def command(spec: RunSpec, *, python: str = sys.executable) -> list[str]:
    """The whole command of a `pushwatch run` child in a fresh interpreter."""
    return [python, "-m", "pushwatch", *to_argv(spec)]


__all__ = [
    "CLOCKS",
    "PLACEMENTS",
    "Clock",
    "Placement",
    "RunSpec",
    "RunSpecError",
    "add_arguments",
    "command",
    "from_args",
    "new_run_id",
    "to_argv",
]
