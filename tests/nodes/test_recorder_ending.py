"""When the recorder ends on its own: the simulator or the router gone for the bound, not a blip."""

from __future__ import annotations

import pytest

from pushwatch.cli import build_parser
from pushwatch.nodes.recorder import DEFAULT_LOST_TIMEOUT_S, Ending, Presence

T = 3.0  # the bound in these tests


def test_a_simulator_not_yet_seen_is_not_lost() -> None:
    presence = Presence(T)
    presence.on_sim(False, 0.0)
    presence.on_routers(0, 0.0)  # no router yet either (still connecting)
    assert presence.lost(1000.0) is None


def test_a_simulator_gone_for_the_bound_ends_the_recording() -> None:
    presence = Presence(T)
    presence.on_sim(True, 0.0)
    presence.on_sim(False, 10.0)
    assert presence.lost(12.9) is None
    assert presence.lost(13.0) == "the simulator has been gone for 3.0 s, with no run summary"


def test_a_blip_shorter_than_the_bound_ends_nothing_and_starts_the_clock_again() -> None:
    presence = Presence(T)
    presence.on_sim(True, 0.0)
    presence.on_sim(False, 10.0)
    presence.on_sim(True, 12.5)  # back within the bound
    assert presence.lost(20.0) is None
    presence.on_sim(False, 20.0)
    presence.on_sim(False, 21.0)  # a repeated "gone" does not move the start
    assert presence.lost(22.9) is None and presence.lost(23.0) is not None


def test_the_router_gone_is_said_first_since_the_simulator_goes_with_it() -> None:
    presence = Presence(T)
    presence.on_routers(1, 0.0)
    presence.on_sim(True, 0.0)
    presence.on_routers(0, 5.0)
    presence.on_sim(False, 5.0)
    assert presence.lost(7.0) is None
    assert presence.lost(8.0) == "the router has been unreachable for 3.0 s"
    presence.on_routers(1, 8.1)
    presence.on_sim(True, 8.2)
    assert presence.lost(100.0) is None


def test_the_first_reason_wins() -> None:
    ending = Ending()
    ending.end("stopped by SIGTERM", 0)
    ending.end("the simulator has been gone", 1)
    assert (ending.reason, ending.code) == ("stopped by SIGTERM", 0) and ending.event.is_set()


def test_the_bound_is_an_option_longer_than_a_blip_and_zenohs_reconnect() -> None:
    # A 3 s blip costs the token ~7 s with Zenoh's default retry (1 s, doubling to 4 s).
    assert DEFAULT_LOST_TIMEOUT_S >= 3.0 + 4.0 + 2.0
    args = build_parser().parse_args(["record", "x.mcap", "--run-id", "r"])
    assert args.lost_timeout_s == DEFAULT_LOST_TIMEOUT_S
    args = build_parser().parse_args(
        ["record", "x.mcap", "--run-id", "r", "--lost-timeout-s", "30"]
    )
    assert args.lost_timeout_s == 30.0
    for bad in ("0", "-1", "soon", "inf", "nan"):
        with pytest.raises(SystemExit):
            build_parser().parse_args(
                ["record", "x.mcap", "--run-id", "r", "--lost-timeout-s", bad]
            )


def test_a_token_lost_just_before_the_router_was_seen_gone_went_with_the_router() -> None:
    # The token's loss comes at once; the router's is only seen at the next poll.
    presence = Presence(T)
    presence.on_routers(1, 0.0)
    presence.on_sim(True, 0.0)
    presence.on_sim(False, 5.0)
    presence.on_routers(0, 5.4)
    assert presence.lost(7.9) is None
    assert presence.lost(8.0) == "the router has been unreachable for 3.0 s"


def test_a_simulator_gone_long_before_the_router_is_the_simulators_loss() -> None:
    presence = Presence(T)
    presence.on_routers(1, 0.0)
    presence.on_sim(True, 0.0)
    presence.on_sim(False, 5.0)
    presence.on_routers(0, 7.5)
    assert presence.lost(8.0) == "the simulator has been gone for 3.0 s, with no run summary"
