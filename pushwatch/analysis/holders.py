"""Whom the formation's figures follow over a run: the holders of pusher_1 … pusher_k, tick by
tick, replayed from the recording's awards and renewals by the simulator's own rule.

The simulator takes a pusher role's new holder into the formation's figures in its
predecessor's place (agents/roles/book.py: who holds which role; sim/metrics.py's
FormationMembers: from the tick it touches the box, no sample before). It publishes the ground
truth of tick t before it applies the claims due at t, so the truth of tick t is measured with
the claims said up to t − 1. Replaying the same messages with the same two rules gives
``pushwatch analyze`` the run's own deviation after a takeover, to the last bit. A recording
without role messages (no auction: the start's pushers throughout) gives the start's pushers.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.roles.book import HolderBook
from bus_schemas.roles import pusher_role
from pushwatch.analysis.timeline import Timeline
from sim.metrics import FormationMembers


@dataclass(frozen=True, slots=True)
class FormationRow:
    """One ground-truth row: the formation's robots then (pusher_1 … pusher_k), and whether
    the simulator sampled its figures at it (False while a new holder is not at the box)."""

    members: tuple[str, ...]
    sampled: bool


def formation_rows(timeline: Timeline) -> list[FormationRow]:
    """The formation's robots and whether each ground-truth row was sampled, row by row."""
    start = {pusher_role(i): robot for i, robot in enumerate(timeline.formation, start=1)}
    book = HolderBook.of_holders(start)
    book.heard(timeline.role_messages)
    follow = FormationMembers(timeline.formation)
    truth = timeline.truth
    rows: list[FormationRow] = []
    for i, tick in enumerate(truth.tick):
        for _role, robot, before in book.due(int(tick) - 1):
            if before is not None:
                follow.replaced(before, robot)
        contact = {name: bool(touching[i]) for name, touching in truth.contact.items()}
        rows.append(FormationRow(follow.members, follow.sampled(contact)))
    return rows


__all__ = ["FormationRow", "formation_rows"]
