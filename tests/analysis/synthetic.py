"""A small recorded run with a hand-computable trajectory, from the real bus contract.

41 control ticks (0..40) at 20 Hz, so 2.0 s of simulation time. Every number is a binary
fraction, so the expected figures are exact in floating point:

- the box moves straight along +x, 0.125 m per tick, from (0, 0) with heading 0;
- the pushers start 0.5 m behind it at y = ±0.6: d(0) = 0.5; from tick 20 on pusher_l lags a
  further 0.0625 m, so d = 0.53125 and the deviation is 0.03125 m on ticks 20..40 (21 of 41):
  mean = 21 × 0.03125 / 41, max = 0.03125;
- one obstacle, the square x ∈ [2, 3], y ∈ [2, 3]: the box's top edge is at y = 0.8, so its
  clearance is 1.2 m; robot radius 0.15: watcher (y = 0) 1.85, pusher_l (y = 0.6) 1.25,
  pusher_r (y = −0.6) 2.45;
- one wheel command above φ̇_MAX = 8 (pusher_r, tick 10: 8.5) ⇒ one violation; one at 8 + 5e-10
  (within the simulator's rounding tolerance) and one at 9 on the final tick (never applied)
  are not violations;
- one collision event at tick 15;
- pusher_l's modes: track_forward on ticks 0..19 and 30..40, avoid_turn_r on 20..29 ⇒ 1.5 s
  and 0.5 s, 2 switches; it loses box contact on ticks 20..29 (contact ratio 31/41);
- the truck is at (5.75, 0): the box ends at (5, 0), 0.75 m away (goal 1 m) ⇒ success.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from bus_schemas.keys import PUSHER_LEFT, PUSHER_RIGHT, ROBOTS, WATCHER, RunKeys
from pushwatch.recording.mcap_writer import RecordingWriter

RUN_ID = "synthetic-run"
TICKS = 40  # the last tick; 41 ground-truth messages
PERIOD_NS = 50_000_000
T0_NS = 1_765_500_000_000_000_000  # wall-clock log time of tick 0
STEP_M = 0.125
D0_M = 0.5
LAG_M = 0.0625
LAG_FROM = 20
PHI_MAX = 8.0
SEED = 7

EXPECTED_MEAN_DEVIATION_M = (21 * (LAG_M / 2)) / 41
EXPECTED_MAX_DEVIATION_M = LAG_M / 2
EXPECTED_FINAL_DISTANCE_M = 0.75
OBSTACLE = [(2.0, 2.0), (3.0, 2.0), (3.0, 3.0), (2.0, 3.0)]


@dataclass
class Options:
    truck_x_m: float = 5.75
    summary: bool = True
    success_in_summary: bool | None = None  # None: what the trajectory says
    reason: str = "box delivered to the truck"
    summary_overrides: dict[str, object] = field(default_factory=dict)
    extra_events: list[tuple[int, str, str]] = field(default_factory=list)  # tick, kind, detail
    duplicate_truth_at: int | None = None
    corrupt_truth_at: int | None = None  # a payload that fails validation
    scene: bool = False  # also write the derived /foxglove/scene channel (via SceneStream)


def pose(x: float, y: float, theta: float = 0.0) -> m.Pose2:
    return m.Pose2(x_m=x, y_m=y, theta_rad=theta)


def box_x(tick: int) -> float:
    return STEP_M * tick


def pusher_l_x(tick: int) -> float:
    return box_x(tick) - D0_M - (LAG_M if tick >= LAG_FROM else 0.0)


def pusher_l_mode(tick: int) -> str:
    return "avoid_turn_r" if LAG_FROM <= tick < 30 else "track_forward"


def world_description(header: m.Header) -> m.WorldDescription:
    return m.WorldDescription(
        header=header,
        scenario="synthetic",
        obstacles=[m.Polygon(vertices=[m.Point(x_m=x, y_m=y) for x, y in OBSTACLE])],
        box_width_m=1.6,
        box_depth_m=0.8,
        truck_width_m=2.0,
        truck_depth_m=4.0,
        robot_radius_m=0.15,
        goal_distance_m=1.0,
        phi_max_radps=PHI_MAX,
        control_period_ns=PERIOD_NS,
    )


def truth_at(header: m.Header, tick: int, truck_x: float) -> m.GroundTruth:
    bx = box_x(tick)
    left_x = pusher_l_x(tick)
    mid_x = (left_x + (bx - D0_M)) / 2
    deviation = abs((bx - mid_x) - D0_M)
    robots = [
        m.RobotTruth(name=WATCHER, pose=pose(bx + 1.5, 0.0), box_contact=False),
        m.RobotTruth(
            name=PUSHER_LEFT,
            pose=pose(left_x, 0.6),
            box_contact=not (LAG_FROM <= tick < 30),
        ),
        m.RobotTruth(name=PUSHER_RIGHT, pose=pose(bx - D0_M, -0.6), box_contact=True),
    ]
    return m.GroundTruth(
        header=header,
        sim_time_ns=tick * PERIOD_NS,
        box=pose(bx, 0.0),
        truck=pose(truck_x, 0.0),
        robots=robots,
        deviation_m=deviation,
        distance_to_goal_m=abs(truck_x - bx),
    )


def wheel(robot: str, tick: int) -> tuple[float, float]:
    if robot == PUSHER_RIGHT and tick == 10:
        return 8.5, 7.0  # above φ̇_MAX: the one violation
    if robot == PUSHER_LEFT and tick == 12:
        return PHI_MAX + 5e-10, 4.0  # rounding, within the tolerance: not a violation
    if robot == WATCHER and tick == TICKS:
        return 9.0, 9.0  # answers the final tick, which the simulator never applies
    return 5.0, 5.0


class _Recording:
    def __init__(self, writer: RecordingWriter, keys: RunKeys, scene: bool) -> None:
        self.writer = writer
        self.keys = keys
        self.sequencers: dict[str, Sequencer] = {}
        self.count = 0
        self.scene = None
        if scene:
            from pushwatch.viz.scene import SceneStream

            self.scene = SceneStream(keys)

    def header(self, key: str, sender: str, tick: int) -> m.Header:
        seq = self.sequencers.setdefault(key, Sequencer(sender))
        return seq.header(tick, tick * PERIOD_NS)

    def put(self, key: str, payload: bytes, tick: int) -> None:
        self.count += 1
        log_time = T0_NS + tick * 5_000_000 + self.count * 1000  # a lockstep run: 10× real time
        self.writer.write(key, payload, log_time_ns=log_time, publish_time_ns=tick * PERIOD_NS)
        if self.scene is not None:
            from pushwatch.viz.scene import scene_topic
            from pushwatch.viz.scene_schema import SCENE_SCHEMA_NAME, scene_schema_bytes

            for scene in self.scene.feed(key, payload):
                if not self.writer.has_channel(scene_topic):
                    self.writer.add_channel(
                        scene_topic,
                        schema_name=SCENE_SCHEMA_NAME,
                        schema_data=scene_schema_bytes(),
                    )
                self.writer.write(
                    scene_topic, scene.payload, log_time_ns=log_time, publish_time_ns=scene.stamp_ns
                )

    def send(self, key: str, msg: m.Struct, tick: int) -> None:
        self.put(key, codec.encode(msg), tick)


def run_messages(rec: _Recording, opts: Options) -> None:
    keys = rec.keys
    rec.send(keys.world, world_description(rec.header(keys.world, "sim", 0)), 0)
    events = [
        (0, "run_started", "scenario synthetic, seed 7, clock lockstep"),
        (15, "collision", "obstacle contact #1"),
        *opts.extra_events,
    ]
    if opts.summary:
        events.append((TICKS, "run_finished", opts.reason))
    events.sort(key=lambda e: e[0])
    for tick in range(TICKS + 1):
        for event_tick, kind, detail in events:
            if event_tick == tick:
                key = keys.events("sim")
                event = m.Event(
                    header=rec.header(key, "sim", tick), kind=kind, source="sim", detail=detail
                )
                rec.send(key, event, tick)
        for robot, y in zip(ROBOTS, (0.0, 0.6, -0.6), strict=True):
            key = keys.pose(robot)
            x = {
                WATCHER: box_x(tick) + 1.5,
                PUSHER_LEFT: pusher_l_x(tick),
                PUSHER_RIGHT: box_x(tick) - D0_M,
            }[robot]
            rec.send(
                key,
                m.RobotPose(header=rec.header(key, "sim", tick), robot=robot, pose=pose(x, y)),
                tick,
            )
        if opts.corrupt_truth_at == tick:
            rec.put(keys.truth, b'{"header": "not a header"}', tick)
        else:
            truth = truth_at(rec.header(keys.truth, "sim", tick), tick, opts.truck_x_m)
            payload = codec.encode(truth)
            rec.put(keys.truth, payload, tick)
            if opts.duplicate_truth_at == tick:
                rec.put(keys.truth, payload, tick)  # the same message delivered twice
        key = keys.clock
        clock = m.ClockTick(
            header=rec.header(key, "sim", tick),
            sim_time_ns=tick * PERIOD_NS,
            control_period_ns=PERIOD_NS,
            clock="lockstep",
        )
        rec.send(key, clock, tick)
        points = [] if tick < 10 else [m.Point(x_m=2.025, y_m=2.025)]
        if tick >= 25:
            points.append(m.Point(x_m=2.075, y_m=2.025))
        key = keys.perception
        perception = m.Perception(
            header=rec.header(key, WATCHER, tick),
            destination_valid=True,
            destination=m.Point(x_m=opts.truck_x_m, y_m=0.0),
            destination_vx_mps=0.0,
            destination_vy_mps=0.0,
            obstacle_points=tuple(points),
            map_resolution_m=0.05,
        )
        rec.send(key, perception, tick)
        for robot in ROBOTS:
            left, right = wheel(robot, tick)
            key = keys.command(robot)
            cmd = m.WheelCommand(
                header=rec.header(key, robot, tick),
                robot=robot,
                phi_l_radps=left,
                phi_r_radps=right,
            )
            rec.send(key, cmd, tick)
            mode = {
                WATCHER: "arrived" if tick == TICKS else "forward",
                PUSHER_LEFT: pusher_l_mode(tick),
                PUSHER_RIGHT: "track_forward",
            }[robot]
            key = keys.state(robot)
            x = {
                WATCHER: box_x(tick) + 1.5,
                PUSHER_LEFT: pusher_l_x(tick),
                PUSHER_RIGHT: box_x(tick) - D0_M,
            }[robot]
            state = m.AgentState(
                header=rec.header(key, robot, tick),
                robot=robot,
                pose=pose(x, 0.0),
                pose_tick=tick,
                mode=mode,
                perception_tick=tick - 1,
            )
            rec.send(key, state, tick)
    if opts.summary:
        final = abs(opts.truck_x_m - box_x(TICKS))
        success = final <= 1.0 if opts.success_in_summary is None else opts.success_in_summary
        fields: dict[str, object] = {
            "success": success,
            "reason": opts.reason,
            "scenario": "synthetic",
            "sim_time_s": TICKS * PERIOD_NS / 1e9,
            "final_distance_m": final,
            "mean_deviation_m": EXPECTED_MEAN_DEVIATION_M,
            "max_deviation_m": EXPECTED_MAX_DEVIATION_M,
            "obstacle_collisions": 1,
            "wheel_limit_violations": 1,
            "ticks": TICKS,
            "seed": SEED,
            "clock": "lockstep",
            "deterministic": True,
        }
        fields.update(opts.summary_overrides)
        key = keys.summary
        summary = m.RunSummary(header=rec.header(key, "sim", TICKS), **fields)  # type: ignore[arg-type]
        rec.send(key, summary, TICKS)


def write_synthetic(path: Path, opts: Options | None = None) -> Path:
    opts = opts or Options()
    keys = RunKeys(RUN_ID)
    metadata = {
        "run": {"run_id": RUN_ID, "keys": "**", "seed": str(SEED), "clock": "lockstep"},
        "scenario": {"name": "synthetic", "toml": "# synthetic test run"},
    }
    with path.open("wb") as stream, RecordingWriter(stream, metadata=metadata) as writer:
        run_messages(_Recording(writer, keys, opts.scene), opts)
    return path
