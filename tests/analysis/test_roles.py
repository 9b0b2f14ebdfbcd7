"""The roles timeline of `pushwatch analyze` (issue 14): tenures, auctions, awards and
hand-overs from the recorded role messages alone."""

from __future__ import annotations

from bus_schemas import codec
from bus_schemas import messages as m
from pushwatch.analysis.roles import Auction, Award, HandOver, Tenure, roles_timeline
from tests.viz.test_scene_roles import takeover_messages

KINDS: dict[str, type[m.RoleRenewal | m.RoleAnnounce | m.RoleAward]] = {
    "renewal": m.RoleRenewal,
    "announce": m.RoleAnnounce,
    "award": m.RoleAward,
}


def decoded() -> list[m.RoleRenewal | m.RoleAnnounce | m.RoleAward]:
    return [codec.decode(KINDS[key.rsplit("/", 1)[-1]], p) for key, p in takeover_messages()]


def test_who_held_what_the_auction_the_award_and_the_hand_over() -> None:
    roles = roles_timeline(decoded(), 10.0)
    assert roles.tenures == [
        Tenure("pusher_1", "pusher_l", 0, 0, 11),
        Tenure("pusher_2", "pusher_r", 0, 0, 2),
        Tenure("watcher", "watcher", 0, 0, 11),
        Tenure("pusher_2", "spare_1", 7, 8, 11),
    ]
    assert roles.auctions == [Auction(5, "pusher_l", ("pusher_2",), 7)]
    assert roles.awards == [Award(7, "pusher_l", 5, (("pusher_2", "spare_1"),))]
    assert roles.hand_overs == [HandOver("pusher_2", "pusher_r", "spare_1", 7, 8)]
    lines = roles.lines()
    assert lines[-1].endswith("hand-over of pusher_2: pusher_r → spare_1")
    assert any("pusher_l awards: pusher_2 to spare_1" in line for line in lines)
    as_json = roles.as_dict()
    assert as_json["hand_overs"][0]["acting_s"] == 0.8


def test_order_and_duplicates_do_not_change_it() -> None:
    messages = decoded()
    assert roles_timeline([*reversed(messages), *messages], 10.0) == roles_timeline(messages, 10.0)


def test_a_run_without_a_hand_over_has_one_tenure_per_role_and_no_bidder_says_so() -> None:
    messages = [x for x in decoded() if not (isinstance(x, m.RoleRenewal) and x.robot == "spare_1")]
    messages = [x for x in messages if not isinstance(x, m.RoleAward)]
    header = m.Header(sender="pusher_l", seq=0, tick=7, stamp_ns=0)
    messages.append(m.RoleAward(header=header, announcer="pusher_l", auction_tick=5,
                                award_tick=7, grants=[]))  # fmt: skip
    roles = roles_timeline(messages, 10.0)
    assert roles.hand_overs == []
    assert roles.awards == [Award(7, "pusher_l", 5, ())]
    assert any("awards: no bidder" in line for line in roles.lines())
