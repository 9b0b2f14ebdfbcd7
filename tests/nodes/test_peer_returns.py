"""A pusher tells how a lost peer came back with the step after the message that told it.

Sent on arrival, the `peer_restarted` event fell before or after the pusher's own events of
that tick, as the message's arrival fell (the events' numbers then differed between runs)."""

from __future__ import annotations

from bus_schemas import codec
from bus_schemas import messages as m
from bus_schemas.keys import PUSHER_LEFT, PUSHER_RIGHT, RunKeys
from bus_schemas.scenario import load_agent_view
from pushwatch.nodes.agent_shell import crew_of
from pushwatch.nodes.pusher import Pusher


class Puts:
    def __init__(self) -> None:
        self.sent: list[tuple[str, bytes]] = []

    def put(self, key: str, payload: bytes) -> None:
        self.sent.append((key, payload))


def test_a_peers_return_is_told_before_the_step_of_the_tick_after_its_message() -> None:
    bus, keys = Puts(), RunKeys("test")
    view = load_agent_view("paper_static")
    pusher = Pusher(bus, keys, view, crew_of(view, PUSHER_LEFT), "left")  # type: ignore[arg-type]
    partner = keys.alive(PUSHER_RIGHT)
    pusher.members.on_alive(partner, True, 0)
    pusher.members.on_alive(partner, False, 9)  # lost while this pusher was at tick 9
    assert pusher._heard(PUSHER_RIGHT, 0, 10) == "peer_restarted"  # its numbers began again
    pusher._tell_returns(10)  # the step of its message's own tick: not yet
    assert bus.sent == []
    pusher._tell_returns(11)
    [(key, payload)] = bus.sent
    event = codec.decode(m.Event, payload)
    assert key == keys.events(PUSHER_LEFT)
    assert (event.kind, event.header.tick) == ("peer_restarted", 10)
    assert event.detail.startswith(PUSHER_RIGHT)
    pusher._tell_returns(12)
    assert len(bus.sent) == 1  # told once
