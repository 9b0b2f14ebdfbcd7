"""`pushwatch resim`: re-run a recorded lockstep run's world from its recorded wheel commands.

The regression check for a change to the world: a fresh simulator is built from the scenario
and seed the recording carries (or from another scenario file, to see what a change does), the
recorded commands of each tick are applied as the simulator applied them, and the resulting
trajectory is compared tick by tick with the recorded ground truth. With an unchanged code base
the trajectory is reproduced exactly (bit for bit: JSON floats round-trip exactly). The pushes
of a recorded fault plan (its push rules) act on the fresh world as they acted on the recorded
one; the scenario's own disturbances come with the scenario and the seed.

A recorded plan's process steps shape the world as they shaped the simulator's: a robot
killed (until its restart) is held still from the kill's tick on, however fresh its last
command, and the body of one that was carried off (its role went to a spare; the recorded
``robot_carried_off`` event says at which tick) leaves the fresh world at that tick too.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import msgspec

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.files import ConfigError
from bus_schemas.keys import SIMULATOR
from bus_schemas.scenario import Push, Scenario, load, loads_as_recorded
from pushwatch.faults.plan import FaultPlan
from pushwatch.faults.plan import loads as load_plan
from pushwatch.faults.schedule import ProcessTimeline
from pushwatch.recording.mcap_format import RecordingError
from pushwatch.recording.mcap_reader import iter_messages, read_metadata
from pushwatch.recording.topics import read_run_topics
from sim.drivers import command_drives, command_timeout_ticks
from sim.world import World


@dataclass(frozen=True)
class Recorded:
    scenario: Scenario
    seed: int
    truths: dict[int, m.GroundTruth]
    commands: dict[tuple[str, int], m.WheelCommand]
    pushes: tuple[tuple[str, Push], ...] = ()  # the recorded fault plan's push rules
    plan: FaultPlan | None = None  # its process steps (kill, restart) hold robots still
    carried_off: dict[int, tuple[str, ...]] = field(default_factory=dict)  # tick → robots


@dataclass(frozen=True)
class ResimReport:
    ticks_compared: int
    identical: bool
    first_divergent_tick: int | None
    max_position_error_m: float
    final_box_error_m: float


def read_recording(path: Path, scenario_override: str | None) -> Recorded:
    meta = read_metadata(path)
    if scenario_override is not None:
        scenario = load(scenario_override)
    else:
        text = meta.get("scenario", {}).get("toml")
        if not text:
            raise RecordingError(f"{path} carries no scenario; pass --scenario")
        scenario, problem = loads_as_recorded(text, f"{path}#scenario")
        if problem is not None:  # recorded before today's checks: re-run what ran
            print(f"pushwatch resim: note: {problem} (today's checks would refuse it; "
                  "re-simulated as recorded)", file=sys.stderr)  # fmt: skip
    if scenario.teams:
        raise RecordingError(
            f"{path}: a run of several teams (`$.teams`): re-simulation is built for one team"
        )
    seed = int(meta.get("run", {}).get("seed", "0"))
    plan_text = meta.get("faults", {}).get("toml")
    plan = load_plan(plan_text, f"{path}#faults") if plan_text else None
    truths: dict[int, m.GroundTruth] = {}
    commands: dict[tuple[str, int], m.WheelCommand] = {}
    carried_off: dict[int, tuple[str, ...]] = {}
    run = read_run_topics(path)  # the run's bus channels, in either topic form
    for msg in iter_messages(path, keys=list(run.keys)):
        kind = codec.type_for_topic(msg.topic)
        if kind is m.GroundTruth:
            truth = codec.decode(m.GroundTruth, msg.payload)
            truths[truth.header.tick] = truth
        elif kind is m.WheelCommand:
            cmd = codec.decode(m.WheelCommand, msg.payload)
            commands.setdefault((cmd.robot, cmd.header.tick), cmd)
        elif kind is m.Event:
            event = codec.decode(m.Event, msg.payload)
            if event.source == SIMULATOR and event.kind == CARRIED_OFF:
                robot = event.detail.split(":", 1)[0]  # "<robot>: lost for good, …"
                tick = event.header.tick
                carried_off[tick] = (*carried_off.get(tick, ()), robot)
    if not truths:
        raise RecordingError(f"{path} holds no ground truth to compare with")
    pushes = () if plan is None else plan.pushes
    return Recorded(scenario, seed, truths, commands, pushes, plan, carried_off)


CARRIED_OFF = "robot_carried_off"  # the simulator's event (nodes/simulator.py)


class _Ended:
    """Who is killed and not restarted at a tick, from the plan's steps in simulation time,
    fired as the simulator fires them (``ProcessTimeline.due`` at the tick's time)."""

    def __init__(self, plan: FaultPlan | None) -> None:
        self._timeline = None if plan is None else ProcessTimeline(plan)
        self.robots: set[str] = set()

    def at(self, sim_time_s: float) -> set[str]:
        if self._timeline is not None:
            for step in self._timeline.due(sim_time_s):
                if step.op == "kill":
                    self.robots.add(step.process)
                elif step.op == "restart":
                    self.robots.discard(step.process)
        return self.robots


def _poses(truth: m.GroundTruth) -> list[tuple[float, float]]:
    return [(truth.box.x_m, truth.box.y_m)] + [(r.pose.x_m, r.pose.y_m) for r in truth.robots]


def _same(a: m.GroundTruth, b: m.GroundTruth) -> bool:
    return a.box == b.box and a.truck == b.truck and a.robots == b.robots


def resimulate(rec: Recorded) -> ResimReport:
    world = World(rec.scenario, rec.seed, rec.pushes)
    last = max(rec.truths)
    first_divergent: int | None = None
    max_err = 0.0
    final_err = 0.0
    compared = 0
    timeout_ticks = command_timeout_ticks(world.control_period_ns)
    driving: dict[str, m.WheelCommand] = {}
    ended = _Ended(rec.plan)
    for tick in range(last + 1):
        gone = ended.at(world.sim_time_ns / 1e9)
        recorded = rec.truths.get(tick)
        if recorded is not None:
            fresh = _truth_message(world, recorded)
            errors = [math.dist(p, q) for p, q in zip(_poses(fresh), _poses(recorded), strict=True)]
            max_err = max(max_err, *errors)
            final_err = errors[0]
            compared += 1
            if first_divergent is None and not _same(fresh, recorded):
                first_divergent = tick
        if tick == last:
            break
        for robot in rec.carried_off.get(tick, ()):
            world.carry_off(robot)
        for robot in world.robot_names:  # as the simulator does: the newest until its timeout
            cmd = rec.commands.get((robot, tick))
            if cmd is not None:
                driving[robot] = cmd
            held = driving.get(robot)
            if (
                robot in gone
                or held is None
                or not command_drives(held.header.tick, tick, timeout_ticks)
            ):
                world.stop(robot)
            else:
                world.set_wheels(robot, held.phi_l_radps, held.phi_r_radps)
        world.advance()
    return ResimReport(compared, first_divergent is None, first_divergent, max_err, final_err)


def _truth_message(world: World, like: m.GroundTruth) -> m.GroundTruth:
    """The world's truth as the message would carry it (so floats compare as recorded)."""
    t = world.truth()

    def pose(p: object) -> m.Pose2:
        return m.Pose2(x_m=p.x_m, y_m=p.y_m, theta_rad=p.theta_rad)  # type: ignore[attr-defined]

    msg = msgspec.structs.replace(
        like,
        box=pose(t.box),
        truck=pose(t.truck),
        robots=[
            m.RobotTruth(name=r.name, pose=pose(r.pose), box_contact=r.box_contact)
            for r in t.robots
        ],
    )
    return codec.decode(m.GroundTruth, codec.encode(msg))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE.mcap")
    parser.add_argument(
        "--scenario", help="re-run against this scenario instead of the recorded one"
    )
    parser.add_argument("--json", action="store_true")


def main(args: argparse.Namespace) -> int:
    try:
        rec = read_recording(Path(args.file), args.scenario)
    except (RecordingError, ConfigError) as err:
        print(f"pushwatch resim: {err}", file=sys.stderr)
        return 2
    report = resimulate(rec)
    if args.json:
        print(json.dumps(asdict(report)))
    else:
        verdict = (
            "reproduced exactly"
            if report.identical
            else (f"DIVERGES from tick {report.first_divergent_tick}")
        )
        print(
            f"{args.file}: {report.ticks_compared} ticks, {verdict}; max position error "
            f"{report.max_position_error_m:.3g} m, final box error {report.final_box_error_m:.3g} m"
        )
    return 0 if report.identical else 1
