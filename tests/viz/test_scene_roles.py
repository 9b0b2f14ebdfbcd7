"""Roles in the Foxglove scene (issue 14): each robot labelled and coloured by the role its
newest renewal before the scene's tick says, open auctions and recent awards drawn at the vacant
role's station; what a scene shows does not depend on when the role messages arrived."""

from __future__ import annotations

import msgspec

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import RunKeys
from pushwatch.viz.roles import RoleBoard, RolesAt
from pushwatch.viz.scene import SceneStream, scene_update
from tests.analysis import synthetic as syn
from tests.analysis.test_foxglove import validator

KEYS = RunKeys("r")
ROBOTS = ("watcher", "pusher_l", "pusher_r", "spare_1")
STATION = m.Pose2(x_m=-0.5, y_m=-0.6, theta_rad=0.0)


def _h(sender: str, tick: int) -> m.Header:
    return m.Header(sender=sender, seq=tick, tick=tick, stamp_ns=tick * syn.PERIOD_NS)


def renewal(robot: str, tick: int, role: str, claim: int = 0) -> tuple[str, bytes]:
    msg = m.RoleRenewal(
        header=_h(robot, tick), robot=robot, role=role, claim_tick=claim, pose=STATION
    )
    return KEYS.role_renewal(robot), codec.encode(msg)


def announce(robot: str, tick: int, close: int) -> tuple[str, bytes]:
    stations = [m.RoleStation(role="pusher_2", station=STATION)]
    msg = m.RoleAnnounce(header=_h(robot, tick), auction_tick=tick, close_tick=close,
                         stations=stations)  # fmt: skip
    return KEYS.role_announce(robot), codec.encode(msg)


def award(robot: str, tick: int, auction: int, to: str | None) -> tuple[str, bytes]:
    grants = [] if to is None else [m.RoleGrant(role="pusher_2", robot=to)]
    msg = m.RoleAward(header=_h(robot, tick), announcer=robot, auction_tick=auction,
                      award_tick=tick, grants=grants)  # fmt: skip
    return KEYS.role_award(robot), codec.encode(msg)


def truth(tick: int) -> m.GroundTruth:
    """The synthetic run's ground truth with a spare parked behind."""
    base = syn.truth_at(_h("sim", tick), tick, 5.75)
    spare = m.RobotTruth(name="spare_1", pose=STATION, box_contact=False)
    return msgspec.structs.replace(base, robots=[*base.robots, spare])


def takeover_messages() -> list[tuple[str, bytes]]:
    """pusher_r silent after tick 2; pusher_l announces pusher_2 at 5 (closes 7), awards it to
    spare_1 at 7, which acts in it from 8."""
    out: list[tuple[str, bytes]] = []
    for tick in range(12):
        out.append(renewal("watcher", tick, "watcher"))
        out.append(renewal("pusher_l", tick, "pusher_1"))
        if tick <= 2:
            out.append(renewal("pusher_r", tick, "pusher_2"))
        out.append(renewal("spare_1", tick, "pusher_2", 7) if tick >= 8 else
                   renewal("spare_1", tick, "spare"))  # fmt: skip
        if tick == 5:
            out.append(announce("pusher_l", 5, 7))
        if tick == 7:
            out.append(award("pusher_l", 7, 5, "spare_1"))
    return out


def board() -> RoleBoard:
    b = RoleBoard(KEYS, ROBOTS)
    for key, payload in takeover_messages():
        b.feed(key, payload)
    return b


def test_a_scene_shows_the_roles_said_before_its_tick() -> None:
    b = board()
    before = b.at(5)
    assert before.acting == {
        "watcher": "watcher", "pusher_l": "pusher_1", "pusher_r": "pusher_2", "spare_1": "spare",
    }  # fmt: skip
    assert before.silent == {"pusher_r": 2}
    assert before.auctions == ()  # announced at 5: shown from the scene of 6
    assert [a.announcer for a in b.at(6).auctions] == ["pusher_l"]
    assert [a.announcer for a in b.at(7).auctions] == ["pusher_l"]
    assert b.at(8).auctions == ()  # closed, awarded at 7
    assert [w.grants for w in b.at(8).awards] == [(("pusher_2", "spare_1"),)]
    assert b.at(8).acting["spare_1"] == "spare"  # it takes the role at 8: said at 8
    assert b.at(9).acting["spare_1"] == "pusher_2" and b.at(9).taken == {"spare_1": 8}


def test_the_scene_labels_colours_and_draws_the_auction_and_the_award() -> None:
    header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
    world = syn.world_description(header)
    b = board()

    def scene(tick: int) -> dict[str, object]:
        return scene_update(world, truth(tick), roles=b.at(tick))

    def labels(s: dict[str, object]) -> dict[str, tuple[str, object]]:
        out = {}
        for e in s["entities"]:  # type: ignore[attr-defined]
            if e["id"].startswith("robot/"):
                out[e["id"][6:]] = (e["texts"][0]["text"], e["cylinders"][0]["color"])
        return out

    def roles_texts(s: dict[str, object]) -> list[str]:
        entity = next(e for e in s["entities"] if e["id"] == "roles")  # type: ignore[attr-defined]
        return [t["text"] for t in entity["texts"]]

    during, after = scene(6), scene(9)
    validator().validate(during)
    validator().validate(after)
    assert labels(during)["watcher"][0] == "watcher · watcher"
    assert labels(during)["pusher_r"][0].startswith("pusher_r · pusher_2 (silent since")
    assert roles_texts(during) == ["pusher_2 vacant · auction by pusher_l, closes 0.3 s"]
    assert roles_texts(after) == ["pusher_2 → spare_1 (awarded 0.3 s)"]
    text, colour = labels(after)["spare_1"]
    assert text.startswith("spare_1 · pusher_2 (took it at")
    assert colour != labels(during)["spare_1"][1]  # the spare turned the role's colour
    # No roles known (an old recording): robots by name, as before.
    plain = scene_update(world, truth(6))
    assert not any(e["id"] == "roles" for e in plain["entities"])


def test_the_scenes_roles_do_not_depend_on_when_the_role_messages_arrived() -> None:
    header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
    world = (KEYS.world, codec.encode(syn.world_description(header)))
    truths = [(KEYS.truth, codec.encode(truth(t))) for t in range(12)]
    roles = takeover_messages()
    by_tick: dict[int, list[tuple[str, bytes]]] = {}
    for key, payload in roles:
        tick = msgspec.json.decode(payload)["header"]["tick"]
        by_tick.setdefault(tick, []).append((key, payload))
    early = [world]
    late = [world]
    for t in range(12):
        early += [*by_tick.get(t, []), truths[t]]
        late += [truths[t], *by_tick.get(t - 1, [])]  # a tick behind the ground truth
    late += by_tick.get(11, [])
    summary = (KEYS.summary, b"{}")

    def scenes(order: list[tuple[str, bytes]]) -> list[bytes]:
        stream = SceneStream(KEYS, interval_ns=0, robots=ROBOTS)
        return [s.payload for k, p in [*order, summary] for s in stream.feed(k, p)]

    first, second = scenes(early), scenes(late)
    assert len(first) == 12 and first == second
    assert b"auction by pusher_l" in first[6] and b"spare_1 \xc2\xb7 pusher_2" in first[9]


def step(op: str, robot: str, tick: int) -> tuple[str, bytes]:
    """A fault plan's step as the simulator publishes it on faults/sim."""
    detail = f"rule: {op} {robot} at {tick / 10:g} s"
    msg = m.Event(header=_h("sim", tick), kind=f"fault_{op}", source="sim", detail=detail)
    return KEYS.faults("sim"), codec.encode(msg)


def test_a_frozen_robots_late_renewals_do_not_change_the_scenes_of_its_freeze() -> None:
    """pusher_r frozen at 3, resumed at 6: it catches up on ticks 3-5 after the resume, so
    whether those renewals are in when the scenes of its freeze are built (two ticks later,
    as SceneStream does) is timing; those scenes read its renewals from before the freeze only,
    so both arrival orders draw the same roles."""

    def scenes(catch_up_at: int) -> list[RolesAt]:
        b = RoleBoard(KEYS, ROBOTS)
        shown = []
        for tick in range(10):
            for key, payload in (renewal("watcher", tick, "watcher"),
                                 renewal("pusher_l", tick, "pusher_1")):  # fmt: skip
                b.feed(key, payload)
            if tick == 3:
                b.feed(*step("freeze", "pusher_r", 3))
            if tick == 6:
                b.feed(*step("resume", "pusher_r", 6))
            if tick == catch_up_at:
                for t in (3, 4, 5):
                    b.feed(*renewal("pusher_r", t, "pusher_2"))
            if tick < 3 or tick >= 6:
                b.feed(*renewal("pusher_r", tick, "pusher_2"))
            if tick >= 2:
                shown.append(b.at(tick - 2))  # the scene of tick - 2, built now
        return shown

    early, late = scenes(catch_up_at=6), scenes(catch_up_at=7)
    assert early == late
    assert early[5].silent == {"pusher_r": 2}  # the scene of tick 5: since its last before
    assert early[7].silent == {}  # back: its renewal of tick 6 is in


def _robot_labels(payload: bytes) -> dict[str, str]:
    scene = msgspec.json.decode(payload)
    return {e["id"][6:]: e["texts"][0]["text"] for e in scene["entities"]
            if e["id"].startswith("robot/")}  # fmt: skip


def test_a_viewer_not_told_the_team_draws_the_one_the_world_names() -> None:
    """The live view is not told the scenario: the run's WorldDescription names the team (its
    start roles), and its scenes then equal those of a stream told the team (the recorder's)."""
    header = m.Header(sender="sim", seq=0, tick=0, stamp_ns=0)
    starts = (("watcher", "watcher"), ("pusher_l", "pusher_1"), ("pusher_r", "pusher_2"),
              ("spare_1", "spare"))  # fmt: skip
    team = [m.TeamMember(id=robot, role=role) for robot, role in starts]
    named = msgspec.structs.replace(syn.world_description(header), team=team)
    messages = [(KEYS.world, codec.encode(named))]
    by_tick: dict[int, list[tuple[str, bytes]]] = {}
    for key, payload in takeover_messages():
        by_tick.setdefault(msgspec.json.decode(payload)["header"]["tick"], []).append(
            (key, payload)
        )
    for t in range(12):
        messages += [(KEYS.truth, codec.encode(truth(t))), *by_tick.get(t, [])]
    summary = (KEYS.summary, b"{}")

    def scenes(stream: SceneStream) -> list[bytes]:
        out = []  # as the live view feeds it: only the keys it says it looks at, as it says
        for key, payload in [*messages, summary]:
            if key in stream.keys:
                out += [s.payload for s in stream.feed(key, payload)]
        return out

    learnt = scenes(SceneStream(KEYS, interval_ns=0))
    told = scenes(SceneStream(KEYS, interval_ns=0, robots=ROBOTS))
    assert len(learnt) == 12 and learnt == told
    assert _robot_labels(learnt[9])["spare_1"].startswith("spare_1 · pusher_2")
    # A world that names no team (a recording from before): the table-form team, as before.
    old = [(KEYS.world, codec.encode(syn.world_description(header))), *messages[1:]]
    stream = SceneStream(KEYS, interval_ns=0)
    plain = [s.payload for k, p in [*old, summary] for s in stream.feed(k, p)]
    assert _robot_labels(plain[9])["spare_1"] == "spare_1"  # by name only, no role
