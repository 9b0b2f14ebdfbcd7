"""Keys without cross-talk by construction (issue 14, item 6): a team's keys live under
``pushwatch/<run>/team/<name>/``, and no key expression a team's robot subscribes to matches
a key of another team; a one-team run keeps the run's own prefix."""

from __future__ import annotations

import pytest

from bus_schemas.keys import (
    SIMULATOR,
    RunKeys,
    matches,
    relative_key,
    sender_of,
    team_of_key,
    topic_of,
)
from tests.bus.teams_world import Tap, team_keys, two_teams, wired_robot

RUN = "r1"


def robots_of(team: str) -> list[str]:
    world = {w.name: w.scenario for w in two_teams().team_worlds()}[team]
    return [r.id for r in world.team]


def test_a_team_has_its_own_prefix_and_a_one_team_run_keeps_the_runs() -> None:
    assert RunKeys(RUN, "a").prefix == "pushwatch/r1/team/a"
    assert RunKeys(RUN, "a").command("a_pusher_l") == "pushwatch/r1/team/a/agent/a_pusher_l/cmd"
    assert RunKeys(RUN).prefix == RunKeys(RUN, "").prefix == "pushwatch/r1"
    assert RunKeys(RUN).command("pusher_l") == "pushwatch/r1/agent/pusher_l/cmd"
    with pytest.raises(ValueError, match="key chunk"):
        RunKeys(RUN, "a/b")


def test_a_team_key_has_its_topic_and_its_sender() -> None:
    key = RunKeys(RUN, "b").command("b_watcher")
    assert topic_of(key) == "/team/b/agent/b_watcher/cmd"
    rel = relative_key(topic_of(key))
    assert rel == "team/b/agent/b_watcher/cmd"
    assert team_of_key(rel) == ("b", "agent/b_watcher/cmd")
    assert sender_of(rel) == "b_watcher"
    assert sender_of("team/b/sim/clock") == sender_of("sim/clock") == SIMULATOR
    assert team_of_key("agent/pusher_l/cmd") == ("", "agent/pusher_l/cmd")


@pytest.mark.parametrize(
    "robot", [f"{t}_{r}" for t in "ab" for r in ("watcher", "pusher_l", "pusher_r")]
)
def test_no_subscription_of_a_teams_robot_matches_another_teams_key(robot: str) -> None:
    mine, other = robot[0], "b" if robot[0] == "a" else "a"
    tap = Tap()
    wired_robot(robot, RUN, tap)
    exprs = tap.subscriptions + tap.watched
    assert exprs and tap.declared == [RunKeys(RUN, mine).alive(robot)]
    theirs = team_keys(RunKeys(RUN, other), robots_of(other))
    crossing = [(e, k) for e in exprs for k in theirs if matches(e, k)]
    assert crossing == []
    # and it hears its own team: its sensors, the clock, its team's states and tokens
    own = RunKeys(RUN, mine)
    for key in (own.clock, own.pose(robot), own.alive(SIMULATOR), own.summary):
        assert any(matches(e, key) for e in exprs), key
    assert all(e.startswith(own.prefix + "/") for e in exprs)


def test_a_one_team_runs_robot_subscribes_as_before_under_the_runs_prefix() -> None:
    from bus_schemas.scenario import load_agent_view
    from pushwatch.nodes.agent_shell import crew_of
    from pushwatch.nodes.robot import Robot

    team, view = load_agent_view("paper_static").for_robot("pusher_l")
    tap = Tap()
    Robot(tap, RunKeys(RUN, team), view, crew_of(view, "pusher_l")).wire()  # type: ignore[arg-type]
    exprs = tap.subscriptions + tap.watched
    assert team == ""
    assert "pushwatch/r1/sim/clock" in exprs and "pushwatch/r1/sim/pusher_l/box" in exprs
    assert not any("/team/" in e for e in exprs)
