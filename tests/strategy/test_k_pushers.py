"""k ≥ 2 pushers (issue 14.5): every generalised equation gives the pair's numbers exactly for
k = 2 and the geometry's for k = 3; all k decide the same from the same snapshot; a pusher
between the outer two holds its station; a peer lost or stale halts every pusher."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import pytest

from agents.roles.stations import formation_stations
from agents.strategy import (
    HeldPerceptions,
    Mode,
    PeerInputs,
    PusherConfig,
    PusherInputs,
    StateRecord,
    TimedPose,
    initial_pusher_memory,
    pusher_tick,
)
from agents.strategy.agreement import agreed_among, agreed_perception_tick
from agents.strategy.formation import formation_centre, formation_step, initial_formation_state
from agents.strategy.geometry import Point, Pose, centroid_robot, virtual_robot
from agents.strategy.k_pushers import (
    inner_mode_wheels,
    inner_pusher_wheels,
    outer_side,
    station_error,
)
from agents.strategy.pusher_tick import decide
from agents.strategy.snapshots import snapshot_plan
from agents.strategy.wheels import (
    STOPPED,
    Turn,
    WheelSpeeds,
    body_velocity,
    common_centre_turn_wheels,
    common_centre_wheels_at,
    satisfies_eq5,
    station_offset_m,
)
from bus_schemas.scenario import BoxSpec
from tests.strategy.conftest import AXLE, BOX, PARAMS, PHI_MAX, ROBOT, SPACING, view
from tests.strategy.readings import mk_box

WIDE_BOX = BoxSpec(width_m=2.4, mass_kg=15.0)
WIDE = 1.8  # the outer pushers of the 2.4 m box, at ±0.9 m (3/8 of its width)
SEEDS = range(200)


def _random_pose(rng: random.Random) -> Pose:
    return Pose(
        x_m=rng.uniform(-50, 50), y_m=rng.uniform(-50, 50), theta_rad=rng.uniform(-math.pi, math.pi)
    )


# ---------------------------------------------------------------------- stations


def test_stations_are_spaced_evenly_and_k2_is_the_pair() -> None:
    assert station_offset_m(1, 2, SPACING) == SPACING / 2.0
    assert station_offset_m(2, 2, SPACING) == -SPACING / 2.0
    assert [station_offset_m(i, 3, WIDE) for i in (1, 2, 3)] == [0.9, 0.0, -0.9]
    four = [station_offset_m(i, 4, 1.5) for i in (1, 2, 3, 4)]
    assert four == pytest.approx([0.75, 0.25, -0.25, -0.75], abs=1e-15)
    with pytest.raises(ValueError, match="no pusher 4 of 3"):
        station_offset_m(4, 3, WIDE)


def test_stations_are_where_the_role_auction_places_the_pushers() -> None:
    """The strategy's offsets are the roles' stations across the box (agents/roles)."""
    stations = formation_stations(WIDE_BOX, ROBOT.radius_m, 3)
    for i in (1, 2, 3):
        assert stations[f"pusher_{i}"].y_m == pytest.approx(station_offset_m(i, 3, WIDE))


def test_outer_sides() -> None:
    assert [outer_side(i, 3) for i in (1, 2, 3)] == ["left", None, "right"]
    assert [outer_side(i, 2) for i in (1, 2)] == ["left", "right"]


# ---------------------------------------------------------------------- Eq. (13)-family turn


@pytest.mark.parametrize("turn", [Turn.LEFT, Turn.RIGHT])
@pytest.mark.parametrize("radius", [0.75, 3.0, 3.5])
def test_the_turn_at_the_pair_offsets_is_the_pairs_bit_for_bit(turn: Turn, radius: float) -> None:
    for side, slot in (("left", 1), ("right", 2)):
        y = station_offset_m(slot, 2, SPACING)
        assert common_centre_wheels_at(
            turn, y, radius, SPACING, AXLE, PHI_MAX
        ) == common_centre_turn_wheels(turn, side, radius, SPACING, AXLE, PHI_MAX)  # type: ignore[arg-type]


@pytest.mark.parametrize("turn", [Turn.LEFT, Turn.RIGHT])
@pytest.mark.parametrize("k", [3, 4])
def test_k_pushers_turn_rigidly_about_one_centre(turn: Turn, k: int) -> None:
    """Every pusher's (v, ω) from Eq. (1): one ω for all, and v/ω its distance from the one
    centre R − s·y_i: a rigid rotation of the line; the outermost wheel at φ̇_MAX, all in
    [0, φ̇_MAX] (Eq. (5))."""
    radius = 3.0
    s = int(turn)
    omegas = []
    for i in range(1, k + 1):
        y = station_offset_m(i, k, WIDE)
        wheels = common_centre_wheels_at(turn, y, radius, WIDE, AXLE, PHI_MAX)
        assert satisfies_eq5(wheels, PHI_MAX)
        v, omega = body_velocity(wheels, ROBOT)
        omegas.append(omega)
        assert v / omega == pytest.approx(s * (radius - s * y), rel=1e-12)
    assert omegas == pytest.approx([omegas[0]] * k, rel=1e-12)
    outer = common_centre_wheels_at(turn, station_offset_m(1 if s < 0 else k, k, WIDE), radius,
                                    WIDE, AXLE, PHI_MAX)  # fmt: skip
    assert max(outer) == pytest.approx(PHI_MAX, rel=1e-12)


def test_a_pusher_between_turns_with_the_outer_pair() -> None:
    """The middle pusher's law is the mean of the outer two's (it is midway in the line)."""
    for mode in (Mode.AVOID_TURN_L, Mode.TRACK_TURN_R):
        middle = inner_mode_wheels(mode, 0.0, PARAMS, ROBOT, WIDE)
        turn = Turn.LEFT if mode is Mode.AVOID_TURN_L else Turn.RIGHT
        radius = PARAMS.turn_radius_m if mode is Mode.AVOID_TURN_L else PARAMS.track_turn_radius_m
        left = common_centre_turn_wheels(turn, "left", radius, WIDE, AXLE, PHI_MAX)
        right = common_centre_turn_wheels(turn, "right", radius, WIDE, AXLE, PHI_MAX)
        assert middle.phi_l_radps == pytest.approx((left.phi_l_radps + right.phi_l_radps) / 2)
        assert middle.phi_r_radps == pytest.approx((left.phi_r_radps + right.phi_r_radps) / 2)
    assert inner_mode_wheels(Mode.TRACK_FORWARD, 0.0, PARAMS, ROBOT, WIDE) == (PHI_MAX, PHI_MAX)
    assert inner_mode_wheels(Mode.STOP, 0.0, PARAMS, ROBOT, WIDE) == STOPPED


# ---------------------------------------------------------------------- the virtual robot


def test_the_centroid_of_two_is_the_paper_midpoint_bit_for_bit() -> None:
    rng = random.Random(7)
    for _ in SEEDS:
        left, right = _random_pose(rng), _random_pose(rng)
        assert centroid_robot((left, right)) == virtual_robot(left, right)
        assert formation_centre(left, right) == virtual_robot(left, right)


def test_the_centroid_of_three_is_the_mean_and_the_circular_mean() -> None:
    poses = (
        Pose(x_m=0.0, y_m=0.9, theta_rad=math.pi - 0.1),
        Pose(x_m=0.3, y_m=0.0, theta_rad=-math.pi + 0.1),  # across ±π from the first
        Pose(x_m=0.0, y_m=-0.9, theta_rad=math.pi),
    )
    vir = centroid_robot(poses)
    assert (vir.x_m, vir.y_m) == pytest.approx((0.1, 0.0), abs=1e-15)
    assert abs(abs(vir.theta_rad) - math.pi) < 1e-12  # not the arithmetic mean (≈ π/3)
    assert formation_centre(poses[0], poses[2], poses[1:2]) == vir
    with pytest.raises(ValueError):
        centroid_robot(poses[:1])


# ---------------------------------------------------------------------- agreement


def _random_held(rng: random.Random) -> HeldPerceptions | None:
    if rng.random() < 0.1:
        return None
    return HeldPerceptions(rng.randrange(-1, 40), rng.getrandbits(32))


def test_agreement_among_two_is_the_pairs_rule() -> None:
    rng = random.Random(3)
    for _ in range(2000):
        own = _random_held(rng) or HeldPerceptions()
        partner, current = _random_held(rng), rng.random() < 0.7
        assert agreed_among(own, ((partner, current),)) == agreed_perception_tick(
            own, partner, current
        )


def test_agreement_among_three_is_the_newest_all_hold() -> None:
    full = (1 << 32) - 1
    own = HeldPerceptions(10, full)  # 0 … 10
    left_out_9 = HeldPerceptions(10, full & ~1)  # all but 9
    up_to_8 = HeldPerceptions(8, full)
    assert agreed_among(own, ((left_out_9, True), (up_to_8, True))) == 8
    assert agreed_among(own, ((left_out_9, True), (HeldPerceptions(10, full), True))) == 10 - 0
    # A peer's state of k−1 missing: its newest older announcement stands in, and ticks newer
    # than it count as held by it (agreement.py), for each of the k as for the partner.
    assert agreed_among(own, ((HeldPerceptions(10, full), True), (up_to_8, False))) == 10
    assert agreed_among(own, ((None, True), (up_to_8, True))) == 8  # None: nothing heard
    # Symmetric: every pusher intersects the same three announcements.
    a, b, c = own, left_out_9, up_to_8
    assert agreed_among(a, ((b, True), (c, True))) == agreed_among(c, ((a, True), (b, True)))


# ---------------------------------------------------------------------- snapshots


def test_a_snapshot_waits_for_every_pushers_state() -> None:
    held = HeldPerceptions(0, 0)
    own = {t: StateRecord(Pose(x_m=0.0, y_m=0.0, theta_rad=0.0), held) for t in range(10)}
    partner = dict(own)
    peer = {t: r for t, r in own.items() if t < 8}  # the peer's states of 8 and 9 are late
    args = {"wait_ticks": 5, "stale_ticks": 20, "partner_gone": False}
    pair = snapshot_plan(10, 7, own, partner, **args)  # type: ignore[arg-type]
    assert [s.tick for s in pair.confirm] == [8, 9] and pair.predict == ()
    assert snapshot_plan(10, 7, own, partner, peers=(), **args) == pair  # type: ignore[arg-type]
    three = snapshot_plan(10, 7, own, partner, peers=(peer,), **args)  # type: ignore[arg-type]
    assert three.confirm == () and [s.tick for s in three.predict] == [8, 9]


# ---------------------------------------------------------------------- the pusher between


def _line(x_m: float = 0.0, theta_rad: float = math.pi / 2) -> tuple[Pose, Pose, Pose]:
    """pusher_1, pusher_2, pusher_3 of the wide box on their stations, virtual robot at
    (x, 0) heading θ."""
    nx, ny = -math.sin(theta_rad), math.cos(theta_rad)
    return tuple(  # type: ignore[return-value]
        Pose(x_m=x_m + y * nx, y_m=y * ny, theta_rad=theta_rad) for y in (0.9, 0.0, -0.9)
    )


FORWARD = replace(
    initial_formation_state(*_line()[::2]), mode=Mode.TRACK_FORWARD, previous=Mode.TRACK_FORWARD
)
FREE = mk_box(-math.pi / 6, math.pi / 15, 1.0, (0.05,) * 5, False)


def test_on_station_the_pusher_between_drives_the_law() -> None:
    left, middle, right = _line()
    error = station_error(middle, left, right, 0.0)
    assert (error.ahead_m, error.lateral_m, error.heading_rad) == pytest.approx((0, 0, 0))
    wheels = inner_pusher_wheels(FORWARD, 2, 3, error, FREE, PARAMS, ROBOT)
    assert wheels == WheelSpeeds(PHI_MAX, PHI_MAX)


def test_the_pusher_between_slows_to_hold_its_station() -> None:
    left, middle, right = _line()
    ahead = Pose(x_m=middle.x_m, y_m=middle.y_m + 0.02, theta_rad=middle.theta_rad)
    wheels = inner_pusher_wheels(
        FORWARD, 2, 3, station_error(ahead, left, right, 0.0), FREE, PARAMS, ROBOT
    )
    assert wheels.phi_l_radps < PHI_MAX and wheels.phi_r_radps < PHI_MAX  # 2 cm ahead: slower
    turned_left = Pose(x_m=middle.x_m, y_m=middle.y_m, theta_rad=middle.theta_rad + 0.02)
    wheels = inner_pusher_wheels(
        FORWARD, 2, 3, station_error(turned_left, left, right, 0.0), FREE, PARAMS, ROBOT
    )
    assert wheels.phi_r_radps < wheels.phi_l_radps == PHI_MAX  # turns back right
    rng = random.Random(5)
    for _ in SEEDS:  # never outside Eq. (5), however far off
        off = Pose(x_m=rng.uniform(-1, 1), y_m=rng.uniform(-1, 1), theta_rad=rng.uniform(-3, 3))
        for mode in (Mode.TRACK_FORWARD, Mode.AVOID_TURN_R, Mode.TRACK_TURN_L):
            state = replace(FORWARD, mode=mode)
            error = station_error(off, left, right, 0.0)
            assert satisfies_eq5(
                inner_pusher_wheels(state, 2, 3, error, FREE, PARAMS, ROBOT), PHI_MAX
            )


# ---------------------------------------------------------------------- one decision for all k


AHEAD = view(Point(x_m=0.0, y_m=15.0))
STARTS = _line()
CONFIGS = {
    slot: PusherConfig(
        side="right" if slot == 3 else "left", start_left=STARTS[0], start_right=STARTS[2],
        params=PARAMS, robot=ROBOT, box=WIDE_BOX, between_starts=(STARTS[1],),
        slot=2 if slot == 2 else 0,
    )
    for slot in (1, 2, 3)
}  # fmt: skip
FULL = (1 << 32) - 1


def _inputs(slot: int, tick: int, held: dict[int, HeldPerceptions], gone: int = 0) -> PusherInputs:
    """Pusher ``slot``'s inputs at ``tick`` with every state of tick−1 in (poses: the line 4 cm
    a tick on), each pusher announcing ``held[slot]``."""
    config = CONFIGS[slot]
    poses = {i: _line(0.0)[i - 1] for i in (1, 2, 3)}
    moved = {i: Pose(x_m=p.x_m, y_m=p.y_m + 0.04 * (tick - 1), theta_rad=p.theta_rad)
             for i, p in poses.items()}  # fmt: skip
    records = {i: {tick - 1: StateRecord(moved[i], held[i])} for i in (1, 2, 3)}
    partner = config.partner_slot
    return PusherInputs(
        tick=tick, own=moved[slot], box=FREE, own_previous=moved[slot],
        partner=TimedPose(tick - 1, moved[partner]), partner_gone=gone == partner,
        joined_tick=0, perceptions={t: AHEAD for t in range(tick)},
        own_held=held[slot], partner_held=held[partner],
        own_states=records[slot], partner_states=records[partner],
        peers={i: PeerInputs(TimedPose(tick - 1, moved[i]), held[i], records[i], gone == i)
               for i in config.peer_slots()},
    )  # fmt: skip


def test_the_three_decide_from_the_perception_all_three_hold() -> None:
    """Each lost a different perception; all three decide from the newest all hold, and reach
    the same formation state: the same mode."""
    held = {
        1: HeldPerceptions(10, FULL),  # 0 … 10
        2: HeldPerceptions(10, FULL & ~1),  # all but 9
        3: HeldPerceptions(9, FULL & ~2),  # 0 … 9 but 7
    }
    outputs = {s: pusher_tick(CONFIGS[s], _inputs(s, 11, held), initial_pusher_memory(CONFIGS[s]))
               for s in (1, 2, 3)}  # fmt: skip
    assert {out.perception_tick for out in outputs.values()} == {8}
    formations = [out.memory.formation for out in outputs.values()]
    assert formations[0].mode is not Mode.STOP
    assert formations[1] == formations[0] == formations[2]
    assert all(satisfies_eq5(out.wheels, PHI_MAX) and out.wheels != STOPPED
               for out in outputs.values())  # fmt: skip


@pytest.mark.parametrize("gone", [1, 2, 3])
def test_any_pusher_lost_halts_every_other(gone: int) -> None:
    held = {i: HeldPerceptions(10, FULL) for i in (1, 2, 3)}
    for slot in (1, 2, 3):
        if slot == gone:
            continue
        memory = initial_pusher_memory(CONFIGS[slot])
        memory = replace(memory, formation=replace(FORWARD, spacing_m=WIDE))
        out = pusher_tick(CONFIGS[slot], _inputs(slot, 11, held, gone=gone), memory)
        assert out.memory.formation.mode is Mode.STOP
        assert out.wheels == STOPPED


def test_a_peer_silent_too_long_halts_the_formation() -> None:
    """The middle pusher's newest state is older than partner_stale_ticks: the outer pushers
    stop as for a stale partner."""
    held = {i: HeldPerceptions(30, FULL) for i in (1, 2, 3)}
    inputs = _inputs(1, 31, held)
    stale = {2: PeerInputs(TimedPose(5, STARTS[1]), held[2], {5: StateRecord(STARTS[1], held[2])})}
    memory = replace(initial_pusher_memory(CONFIGS[1]), formation=replace(FORWARD, spacing_m=WIDE))
    out = pusher_tick(CONFIGS[1], replace(inputs, peers=stale), memory)
    assert out.memory.formation.mode is Mode.STOP and out.wheels == STOPPED


def _moving(slot: int, ticks: range) -> dict[int, Pose]:
    start = STARTS[slot - 1]
    return {t: Pose(x_m=start.x_m, y_m=start.y_m + 0.04 * t, theta_rad=start.theta_rad)
            for t in ticks}  # fmt: skip


@pytest.mark.parametrize(("last_heard", "as_said"), [(17, False), (12, True)])
def test_a_silent_peer_is_carried_on_while_late_then_taken_as_it_last_said(
    last_heard: int, as_said: bool
) -> None:
    """The middle pusher's view of pusher_3, whose states stopped at ``last_heard``: carried
    by its own motion while it may just be late (LATE_STATE_WAIT_S), then as it last said,
    as an outer pusher takes its silent partner — its robot stops at the drivers' timeout;
    modelled driving on, the middle one pushed on alone while the cut-off one stood."""
    tick, held = 20, HeldPerceptions(18, FULL)
    own, left = _moving(2, range(10, tick)), _moving(1, range(10, tick))
    right = _moving(3, range(10, last_heard + 1))
    config = CONFIGS[2]
    inputs = replace(
        _inputs(2, tick, {i: held for i in (1, 2, 3)}),
        own=own[tick - 1], own_previous=own[tick - 1],
        partner=TimedPose(tick - 1, left[tick - 1]),
        own_states={t: StateRecord(p, held) for t, p in own.items()},
        partner_states={t: StateRecord(p, held) for t, p in left.items()},
        peers={3: PeerInputs(TimedPose(last_heard, right[last_heard]), held,
                             {t: StateRecord(p, held) for t, p in right.items()})},
    )  # fmt: skip
    memory = replace(initial_pusher_memory(config), formation=replace(FORWARD, spacing_m=WIDE))
    _, _, _, team = decide(config, inputs, memory)
    assert team is not None
    carried = _moving(3, range(tick - 1, tick))[tick - 1]
    want = right[last_heard] if as_said else carried
    assert (team[3].x_m, team[3].y_m, team[3].theta_rad) == pytest.approx(
        (want.x_m, want.y_m, want.theta_rad), abs=1e-9
    )


@pytest.mark.parametrize(("last_heard", "halts"), [(17, False), (12, True)])
def test_a_pusher_between_silent_beyond_the_late_wait_halts_the_outer_ones(
    last_heard: int, halts: bool
) -> None:
    """pusher_1's view of pusher_2 (between), whose states stopped at ``last_heard``: late, it
    is carried on and pusher_1 pushes on; silent longer than a late state may be, it halts the
    formation — no feedback of the outer pair holds a pusher between, so pushing on until it
    is stale (2 s) left it 1.2 m behind (the hunt: a partition of pusher_2, 26.4–28.9 s)."""
    tick, held = 20, HeldPerceptions(18, FULL)
    own, right = _moving(1, range(10, tick)), _moving(3, range(10, tick))
    middle = _moving(2, range(10, last_heard + 1))
    config = CONFIGS[1]
    inputs = replace(
        _inputs(1, tick, {i: held for i in (1, 2, 3)}),
        own=own[tick - 1], own_previous=own[tick - 1],
        partner=TimedPose(tick - 1, right[tick - 1]),
        own_states={t: StateRecord(p, held) for t, p in own.items()},
        partner_states={t: StateRecord(p, held) for t, p in right.items()},
        peers={2: PeerInputs(TimedPose(last_heard, middle[last_heard]), held,
                             {t: StateRecord(p, held) for t, p in middle.items()})},
    )  # fmt: skip
    memory = replace(initial_pusher_memory(config), formation=replace(FORWARD, spacing_m=WIDE))
    out = pusher_tick(config, inputs, memory)
    assert (out.memory.formation.mode is Mode.STOP) is halts
    assert (out.wheels == STOPPED) is halts


def test_k2_formation_step_without_peers_is_unchanged() -> None:
    left, _, right = _line()
    state = replace(initial_formation_state(left, right), mode=Mode.TRACK_FORWARD)
    a = formation_step(state, left, right, AHEAD, PARAMS, ROBOT, BOX)
    b = formation_step(state, left, right, AHEAD, PARAMS, ROBOT, BOX, between=())
    assert a == b


def test_eq16_for_k_is_the_pairs_and_the_centroids_speed() -> None:
    from agents.strategy.wheels import eq16_virtual_speed, eq16_virtual_speed_k

    rng = random.Random(11)
    for _ in SEEDS:
        q2 = WheelSpeeds(rng.uniform(0, PHI_MAX), rng.uniform(0, PHI_MAX))
        q3 = WheelSpeeds(rng.uniform(0, PHI_MAX), rng.uniform(0, PHI_MAX))
        for turning in (False, True):
            assert eq16_virtual_speed_k(turning, (q2, q3), ROBOT.wheel_radius_m) == (
                eq16_virtual_speed(turning, q2, q3, ROBOT.wheel_radius_m)
            )
    # Three pushers in a common-centre turn: the centroid (offset 0) moves at ω·R.
    radius = 3.0
    wheels = [common_centre_wheels_at(Turn.RIGHT, station_offset_m(i, 3, WIDE), radius, WIDE,
                                      AXLE, PHI_MAX) for i in (1, 2, 3)]  # fmt: skip
    v_vir = eq16_virtual_speed_k(True, wheels, ROBOT.wheel_radius_m)
    _, omega = body_velocity(wheels[0], ROBOT)
    assert v_vir == pytest.approx(abs(omega) * radius, rel=1e-12)
    assert v_vir == pytest.approx(ROBOT.wheel_radius_m * PHI_MAX * radius / (radius + 0.9 + 0.15))


def test_a_takeover_docks_at_the_slots_station_beside_its_partner() -> None:
    from agents.strategy.takeover import TakeoverConfig

    for slot, side in ((1, "left"), (2, "right")):
        assert TakeoverConfig.for_slot(slot, 3 - slot, 2, SPACING, ROBOT, BOX) == (
            TakeoverConfig.for_pair(side, SPACING, ROBOT, BOX)  # type: ignore[arg-type]
        )
    middle = TakeoverConfig.for_slot(2, 1, 3, WIDE, ROBOT, WIDE_BOX)
    rear_x = -(WIDE_BOX.depth_m / 2.0 + ROBOT.radius_m)
    assert middle.dock_in_box == Point(x_m=rear_x, y_m=0.0)
    assert middle.partner_in_box == Point(x_m=rear_x, y_m=0.9)
    right = TakeoverConfig.for_slot(3, 1, 3, WIDE, ROBOT, WIDE_BOX)
    assert right.dock_in_box == Point(x_m=rear_x, y_m=-0.9)
