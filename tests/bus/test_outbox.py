"""Outbox: one gap-free seq per (sender, key) on a bus, however many Outboxes put there."""

from __future__ import annotations

from typing import cast

from bus_schemas import codec
from bus_schemas import messages as m
from pushwatch.bus.outbox import Outbox
from pushwatch.bus.zenoh_bus import Bus


class Wire:
    """What a Bus's put sees: (key, payload) in order."""

    def __init__(self) -> None:
        self.puts: list[tuple[str, bytes]] = []

    def put(self, key: str, payload: bytes) -> None:
        self.puts.append((key, payload))


def seqs(wire: Wire, key: str) -> list[tuple[str, int]]:
    events = [codec.decode(m.Event, p) for k, p in wire.puts if k == key]
    return [(e.header.sender, e.header.seq) for e in events]


def test_two_outboxes_of_one_sender_share_a_keys_sequence() -> None:
    # The simulator's own outbox and its fault layer's both put on faults/sim.
    wire = Wire()
    bus = cast(Bus, wire)
    own, fault_layer = Outbox(bus, "sim"), Outbox(bus, "sim")
    own.event("faults/sim", 1, 0, "fault_kill", "")
    fault_layer.event("faults/sim", 2, 0, "fault_drop", "")
    own.event("faults/sim", 3, 0, "fault_restart", "")
    fault_layer.event("events/sim", 3, 0, "other_key", "")
    assert seqs(wire, "faults/sim") == [("sim", 0), ("sim", 1), ("sim", 2)]
    assert seqs(wire, "events/sim") == [("sim", 0)]


def test_other_senders_and_other_buses_count_on_their_own() -> None:
    wire, other_wire = Wire(), Wire()
    a, b = Outbox(cast(Bus, wire), "a"), Outbox(cast(Bus, wire), "b")
    again = Outbox(cast(Bus, other_wire), "a")  # a restarted node: a new bus, seq from 0
    for out in (a, b, a):
        out.event("events/x", 0, 0, "k", "")
    again.event("events/x", 0, 0, "k", "")
    assert seqs(wire, "events/x") == [("a", 0), ("b", 0), ("a", 1)]
    assert seqs(other_wire, "events/x") == [("a", 0)]
