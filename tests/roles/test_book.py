"""Who holds which role over a run (agents/roles/book.py): the book the simulator keeps and
`pushwatch analyze` replays, so it must not depend on the order messages came in."""

from __future__ import annotations

import itertools

from agents.roles.book import HolderBook
from bus_schemas import messages as m

START = {"watcher": "watcher", "pusher_1": "pusher_l", "pusher_2": "pusher_r", "spare": "s"}


def _header(sender: str, tick: int) -> m.Header:
    return m.Header(sender=sender, seq=tick, tick=tick, stamp_ns=tick * 100_000_000)


def award(announcer: str, tick: int, *grants: tuple[str, str]) -> m.RoleAward:
    return m.RoleAward(
        header=_header(announcer, tick), announcer=announcer, auction_tick=tick - 2,
        award_tick=tick, grants=[m.RoleGrant(role=r, robot=robot) for r, robot in grants],
    )  # fmt: skip


def renewal(robot: str, tick: int, role: str, claim_tick: int) -> m.RoleRenewal:
    return m.RoleRenewal(
        header=_header(robot, tick), robot=robot, role=role, claim_tick=claim_tick,
        pose=m.Pose2(x_m=0.0, y_m=0.0, theta_rad=0.0),
    )  # fmt: skip


def test_the_start_holds_until_an_award_is_due_then_the_newer_award_fills_the_role() -> None:
    book = HolderBook.of_holders(START)
    assert "spare" not in book.holders
    book.heard([award("pusher_l", 40, ("pusher_2", "spare_1"))])
    assert book.due(39) == [] and book.holder("pusher_2") == "pusher_r"
    assert book.due(40) == [("pusher_2", "spare_1", "pusher_r")]
    assert book.due(41) == [] and book.holder("pusher_2") == "spare_1"
    # A renewal by an older claim does not take the role back.
    book.heard([renewal("spare_2", 42, "pusher_2", 30)])
    assert book.due(42) == [] and book.holder("pusher_2") == "spare_1"


def test_two_awards_of_one_tick_the_lower_id_stands_in_whatever_order_they_came() -> None:
    messages: list[m.RoleAward | m.RoleRenewal] = [
        award("spare_1", 50, ("pusher_2", "spare_1")),
        award("pusher_l", 50, ("pusher_2", "spare_2")),
        renewal("spare_2", 51, "pusher_2", 50),
        renewal("spare_1", 51, "pusher_2", 50),
    ]
    outcomes = set()
    for order in itertools.permutations(messages):
        book = HolderBook.of_holders(START)
        book.heard(order)
        changes = book.due(60)
        outcomes.add((tuple(changes), book.holder("pusher_2")))
    assert outcomes == {((("pusher_2", "spare_1", "pusher_r"),), "spare_1")}
