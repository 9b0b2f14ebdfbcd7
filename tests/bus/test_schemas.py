"""The bus contract: every type round-trips, validates against its own JSON Schema, rejects junk."""

from __future__ import annotations

import json

import jsonschema
import msgspec
import pytest

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.header import Sequencer
from bus_schemas.keys import PUSHER_LEFT, RunKeys, check_chunk, partner_of

H = m.Header(sender="sim", seq=3, tick=7, stamp_ns=350_000_000)
P = m.Pose2(x_m=1.0, y_m=-2.0, theta_rad=0.5)

SAMPLES: list[m.Message] = [
    m.ClockTick(header=H, sim_time_ns=350_000_000, control_period_ns=50_000_000, clock="lockstep"),
    m.RobotPose(header=H, robot="watcher", pose=P),
    m.LidarScan(header=H, robot="watcher", angle_min_rad=-3.1, angle_increment_rad=0.087, range_max_m=5.0, ranges_m=[1.0, 5.0]),
    m.TargetSighting(header=H, robot="watcher", visible=True, range_m=12.0, bearing_rad=0.3),
    m.BoxSensing(header=H, robot="pusher_l", angle_min_rad=-0.5, angle_increment_rad=0.25, range_max_m=1.0, ranges_m=[0.0, 0.01], in_contact=True),
    m.Perception(header=H, destination_valid=True, destination=m.Point(x_m=5.0, y_m=15.0), destination_vx_mps=0.1, destination_vy_mps=0.0, obstacle_points=(m.Point(x_m=1.2, y_m=4.6),), map_resolution_m=0.05),
    m.WheelCommand(header=H, robot="pusher_r", phi_l_radps=8.0, phi_r_radps=0.0),
    m.AgentState(header=H, robot="pusher_r", pose=P, pose_tick=7, mode="track_forward", perception_tick=6),
    m.GroundTruth(header=H, sim_time_ns=1, box=P, truck=P, robots=[m.RobotTruth(name="watcher", pose=P, box_contact=False)], deviation_m=0.001, distance_to_goal_m=3.0),
    m.WorldDescription(header=H, scenario="paper_static", obstacles=[m.Polygon(vertices=[m.Point(x_m=0.0, y_m=0.0)])], box_width_m=1.6, box_depth_m=0.8, truck_width_m=2.0, truck_depth_m=4.0, robot_radius_m=0.15, goal_distance_m=1.0, phi_max_radps=8.0, control_period_ns=50_000_000),
    m.Event(header=H, kind="collision", source="sim", detail="obstacle contact #1"),
    m.RunSummary(header=H, success=True, reason="ok", scenario="paper_static", sim_time_s=40.0, final_distance_m=0.9, mean_deviation_m=0.003, max_deviation_m=0.01, obstacle_collisions=0, wheel_limit_violations=0, ticks=800, seed=0, clock="lockstep", deterministic=True),
    m.Disturbance(header=H, sim_time_ns=1, box_mass_kg=12.5, box_com_x_m=0.05, box_com_y_m=-0.1, box_ground_mu=0.3, robots=[m.RobotFloor(name="pusher_l", traction_mu=0.4, wheel_scale_l=0.98, wheel_scale_r=1.01)], pushes=[m.PushRecord(source="scenario", impulse_x_ns=0.0, impulse_y_ns=15.0, duration_s=0.0, point=m.Point(x_m=0.0, y_m=3.0))]),
    m.RoleAnnounce(header=H, auction_tick=7, close_tick=9, stations=[m.RoleStation(role="pusher_2", station=P)]),
    m.RoleBid(header=H, robot="spare_1", announcer="watcher", auction_tick=7, costs=[m.RoleCost(role="pusher_2", cost_m=1.25)]),
    m.RoleAward(header=H, announcer="watcher", auction_tick=7, award_tick=9, grants=[m.RoleGrant(role="pusher_2", robot="spare_1")]),
    m.RoleRenewal(header=H, robot="spare_1", role="pusher_2", claim_tick=9, pose=P),
]  # fmt: skip


def test_every_message_type_has_a_sample() -> None:
    assert {type(s) for s in SAMPLES} == set(m.MESSAGE_TYPES)


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda s: type(s).__name__)
def test_round_trip_is_exact(msg: m.Message) -> None:
    payload = codec.encode(msg)
    assert codec.decode(type(msg), payload) == msg
    assert codec.encode(codec.decode(type(msg), payload)) == payload


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda s: type(s).__name__)
def test_payload_validates_against_its_json_schema(msg: m.Message) -> None:
    schema = json.loads(codec.json_schema_bytes(type(msg)))
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(json.loads(codec.encode(msg)), schema)
    assert schema["$id"] == codec.schema_name(type(msg))


@pytest.mark.parametrize(
    "payload",
    [
        b"",
        b"{",
        b"[]",
        b'{"header": {"sender": "x", "seq": 0, "tick": 0, "stamp_ns": 0}}',
        b'{"header": {"sender": "x", "seq": -1, "tick": 0, "stamp_ns": 0}, "robot": "a", "phi_l_radps": 1, "phi_r_radps": 1}',
        b'{"header": {"sender": "x", "seq": 0, "tick": 0, "stamp_ns": 0}, "robot": "a", "phi_l_radps": null, "phi_r_radps": 1}',
        b'{"header": {"sender": "x", "seq": 0, "tick": 0, "stamp_ns": 0}, "robot": "a", "phi_l_radps": 1e999, "phi_r_radps": 1}',
        b'{"header": {"sender": "x", "seq": 0, "tick": 0, "stamp_ns": 0}, "robot": "a", "phi_l_radps": 1, "phi_r_radps": 1, "extra": 1}',
        b'{"header": {"sender": "a/b", "seq": 0, "tick": 0, "stamp_ns": 0}, "robot": "a", "phi_l_radps": 1, "phi_r_radps": 1}',
    ],
)
def test_decoder_rejects_malformed_payloads(payload: bytes) -> None:
    with pytest.raises(msgspec.DecodeError):
        codec.decode(m.WheelCommand, payload)


def test_nan_never_decodes_as_a_number() -> None:
    # codec.encode refuses it (tests/bus/test_encode.py); a foreign publisher may not.
    bad = m.WheelCommand(header=H, robot="a", phi_l_radps=float("nan"), phi_r_radps=0.0)
    with pytest.raises(msgspec.ValidationError):
        codec.decode(m.WheelCommand, msgspec.json.encode(bad))


def test_messages_are_frozen_and_keyword_only() -> None:
    with pytest.raises(AttributeError):
        SAMPLES[0].header = H  # type: ignore[misc]
    with pytest.raises(TypeError):
        m.Point(1.0, 2.0)  # type: ignore[call-arg]


def test_keys_live_under_the_run_prefix_and_map_to_their_types() -> None:
    keys = RunKeys("t1")
    expected = {
        keys.clock: m.ClockTick,
        keys.pose("watcher"): m.RobotPose,
        keys.lidar("watcher"): m.LidarScan,
        keys.target("watcher"): m.TargetSighting,
        keys.box_sensing("pusher_l"): m.BoxSensing,
        keys.perception: m.Perception,
        keys.command("pusher_r"): m.WheelCommand,
        keys.state("pusher_r"): m.AgentState,
        keys.truth: m.GroundTruth,
        keys.world: m.WorldDescription,
        keys.summary: m.RunSummary,
        keys.disturbance: m.Disturbance,
        keys.role_announce("watcher"): m.RoleAnnounce,
        keys.role_bid("spare_1"): m.RoleBid,
        keys.role_award("watcher"): m.RoleAward,
        keys.role_renewal("pusher_l"): m.RoleRenewal,
        keys.events("sim"): m.Event,
    }
    for key, kind in expected.items():
        assert key.startswith("pushwatch/t1/")
        assert codec.type_for_key(key) is kind
    assert codec.type_for_key("pushwatch/t1/unknown") is None
    assert codec.type_for_key("other/t1/sim/clock") is None


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "$x", "a?b", "@x", "a#"])
def test_run_ids_must_be_one_plain_chunk(bad: str) -> None:
    with pytest.raises(ValueError):
        check_chunk(bad)


def test_sequencer_counts_without_gaps() -> None:
    seq = Sequencer("watcher")
    headers = [seq.header(tick=t, stamp_ns=t * 50) for t in range(5)]
    assert [h.seq for h in headers] == [0, 1, 2, 3, 4]
    assert headers[3] == m.Header(sender="watcher", seq=3, tick=3, stamp_ns=150)


def test_partner_of_swaps_pushers() -> None:
    assert partner_of(PUSHER_LEFT) == "pusher_r"
    assert partner_of("pusher_r") == PUSHER_LEFT


@pytest.mark.parametrize(
    ("pattern", "key", "expected"),
    [
        ("pushwatch/r/**", "pushwatch/r/sim/clock", True),
        ("pushwatch/r/**", "pushwatch/r", True),
        ("pushwatch/r/*/clock", "pushwatch/r/sim/clock", True),
        ("pushwatch/r/*", "pushwatch/r/sim/clock", False),
        ("pushwatch/r/agent/*/cmd", "pushwatch/r/agent/pusher_l/cmd", True),
        ("pushwatch/r/agent/*/cmd", "pushwatch/r/agent/pusher_l/state", False),
        ("pushwatch/r/agent/pusher_$*/cmd", "pushwatch/r/agent/pusher_r/cmd", True),
        ("pushwatch/r/agent/pusher_$*/cmd", "pushwatch/r/agent/watcher/cmd", False),
        ("pushwatch/**/cmd", "pushwatch/r/agent/watcher/cmd", True),
        ("pushwatch/q/**", "pushwatch/r/sim/clock", False),
    ],
)
def test_key_expression_matching(pattern: str, key: str, expected: bool) -> None:
    from bus_schemas.keys import matches

    assert matches(pattern, key) is expected


def test_an_agent_state_without_the_held_perceptions_decodes_with_their_defaults() -> None:
    """Recordings made before the fields existed (and the watcher's states) still decode."""
    old = (
        b'{"header": {"sender": "pusher_l", "seq": 0, "tick": 7, "stamp_ns": 0}, '
        b'"robot": "pusher_l", "pose": {"x_m": 0, "y_m": 0, "theta_rad": 0}, "pose_tick": 7, '
        b'"mode": "stop", "perception_tick": -1}'
    )
    state = codec.decode(m.AgentState, old)
    assert (state.held_perception_tick, state.held_perception_mask) == (-1, 0)
    held = msgspec.structs.replace(state, held_perception_tick=6, held_perception_mask=2**32 - 1)
    assert codec.decode(m.AgentState, codec.encode(held)) == held
    for bad in (b'"held_perception_mask": 4294967296', b'"held_perception_tick": -2'):
        with pytest.raises(msgspec.ValidationError):
            codec.decode(m.AgentState, old[:-1] + b", " + bad + b"}")
