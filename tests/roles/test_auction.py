"""The role auction's rules, one test each (agents/roles/auction.py), over the pure lockstep bus."""

from __future__ import annotations

from agents.roles.auction import LISTEN_TICKS, grant
from agents.roles.drafts import Bid
from agents.roles.fitness import cost
from agents.roles.network import Faults
from agents.roles.stations import formation_stations, start_stations
from bus_schemas.scenario import BoxSpec, load_agent_view
from tests.roles.team import GRACE, HOLDERS, holders_at, network, pose


def test_the_scenarios_roles_hold_from_the_first_tick_with_no_auction() -> None:
    net = network()
    net.run(20)
    for tick in range(20):
        assert holders_at(net, tick) == {role: [robot] for role, robot in HOLDERS.items()}
    assert not any(record.events for record in net.history)


def test_a_silent_holder_loses_its_role_after_the_grace_to_the_nearest_spare() -> None:
    net = network(Faults(down=lambda tick, robot: robot == "pusher_r" and tick >= 10))
    net.run(40)
    last_renewal = 9
    assert holders_at(net, last_renewal + GRACE + 3)["pusher_2"] == []  # not yet: grace + auction
    took = [(r.tick, e) for r in net.history for e in r.events if e[1] == "took"]
    # Vacant once silent for more than the grace; announced then, awarded 2 ticks later, taken
    # the tick after: spare_1 is nearer to pusher_r's last pose than spare_2.
    assert took == [
        (last_renewal + GRACE + 1 + 3, ("spare_1", "took", "pusher_2", "awarded at tick 17"))
    ]
    assert holders_at(net, 39) == {
        "pusher_1": ["pusher_l"],
        "pusher_2": ["spare_1"],
        "watcher": ["watcher"],
    }


def test_a_holder_back_within_the_grace_keeps_its_role() -> None:
    # Back, and done listening, before the grace is out (with the default 40 ticks: 3.7 s).
    back = 10 + GRACE - LISTEN_TICKS - 1
    net = network(Faults(down=lambda tick, robot: robot == "watcher" and 10 <= tick < back))
    net.run(40)
    assert not [
        e
        for r in net.history
        for e in r.events
        if e[1] in ("announced", "took") and e[0] != "watcher"
    ]
    assert holders_at(net, 39)["watcher"] == ["watcher"]
    # It listened three ticks and took its initial role back, renewed by nobody meanwhile.
    assert holders_at(net, back + LISTEN_TICKS - 1)["watcher"] == []
    assert holders_at(net, back + LISTEN_TICKS)["watcher"] == ["watcher"]


def test_a_robot_back_after_its_role_was_taken_stays_a_spare() -> None:
    net = network(Faults(down=lambda tick, robot: robot == "pusher_r" and 10 <= tick < 30))
    net.run(50)
    assert holders_at(net, 49)["pusher_2"] == ["spare_1"]
    assert net.history[49].acting["pusher_r"] is None


def test_after_a_partition_heals_the_earlier_award_stands_and_the_other_steps_down() -> None:
    # pusher_r cut off from everybody (both ways) from tick 10 to 29: the others give its
    # role to spare_1; pusher_r, alone, goes on holding it by the scenario's claim (tick 0).
    def link(tick: int, sender: str, receiver: str) -> int | None:
        return None if 10 <= tick < 30 and "pusher_r" in (sender, receiver) else 0

    net = network(Faults(link=link))
    net.run(45)
    both = [t for t in range(45) if len(holders_at(net, t)["pusher_2"]) > 1]
    assert both and max(both) == 30  # the heal tick only: heard the next tick, stepped down
    steps = [(r.tick, e[0]) for r in net.history for e in r.events if e[1] == "stepped_down"]
    assert steps == [(31, "spare_1")]
    assert holders_at(net, 44)["pusher_2"] == ["pusher_r"]
    assert net.history[44].acting["spare_1"] is None  # a robot that lost its role stops acting


def test_roles_nobody_holds_at_the_start_are_auctioned_at_once_one_robot_each() -> None:
    net = network(holders={"watcher": "watcher"})
    net.run(10)
    assert holders_at(net, 2)["pusher_1"] == []  # awarded at tick 2, taken at 3
    assert all(len(robots) == 1 for robots in holders_at(net, 3).values())
    assert all(len(robots) == 1 for robots in holders_at(net, 9).values())
    # One auction went on (the smallest key: tick 0, the lowest id), the others dropped theirs.
    awards = [e for r in net.history for e in r.events if e[1] == "awarded"]
    assert [e[0] for e in awards] == ["pusher_l"]


def test_the_same_inputs_give_the_same_awards_whatever_the_delivery_order() -> None:
    down = Faults(down=lambda tick, robot: robot in ("pusher_r", "watcher") and tick >= 8)
    runs = [network(down, reverse=reverse).run(40) for reverse in (False, True, False)]
    assert runs[0] == runs[1] == runs[2]


def test_grants_go_by_cost_then_id_and_one_role_per_robot() -> None:
    bids = [
        Bid("b", 5, "a", 3, (("pusher_1", 1.0), ("watcher", 0.5))),
        Bid("c", 5, "a", 3, (("pusher_1", 1.0), ("watcher", 0.2))),
        Bid("d", 5, "a", 3, (("watcher", 2.0),)),
    ]
    order = ("pusher_1", "pusher_2", "watcher")
    # pusher_1 first (fill order): b and c tie at 1.0, the lower id wins; then the watcher.
    assert grant(["watcher", "pusher_1"], bids, order) == [("pusher_1", "b"), ("watcher", "c")]
    assert grant(["watcher", "pusher_1"], list(reversed(bids)), order) == grant(
        ["pusher_1", "watcher"], bids, order
    )


def test_the_cost_is_distance_and_turning() -> None:
    station = pose(2.0, 0.0)
    assert cost(pose(0.0, 0.0), station) == 2.0
    facing_away = cost(pose(0.0, 0.0, 3.14159), station)
    assert 2.9 < facing_away < 3.0  # + 0.3 m/rad × π: turn to face it
    assert cost(station, pose(2.0, 0.0, 1.0)) == 0.3  # at it: turn to its heading


def test_the_formation_stations_are_the_shipped_start_poses() -> None:
    stations = formation_stations(BoxSpec(), 0.15, 2)
    assert (stations["pusher_1"].x_m, stations["pusher_1"].y_m) == (-0.55, 0.6000000000000001)
    assert abs(stations["pusher_2"].y_m + 0.6) < 1e-12
    assert (stations["watcher"].x_m, stations["watcher"].y_m) == (1.5, 0.0)
    view = load_agent_view("paper_static")
    assert start_stations(view)["pusher_2"] == pose(-0.55, -0.6)
