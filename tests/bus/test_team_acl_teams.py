"""Secured profiles for several teams (issue 14, item 6): each team's robots get rules under
their team's prefix only, so that no robot of one team may publish, subscribe to or receive a
key of another; the templates let the simulator, recorder and viewer span the teams. Checked
on the generated text with the key-expression matcher, without a router."""

from __future__ import annotations

import re

import pytest

from bus_schemas.keys import SIMULATOR, RunKeys, matches
from pushwatch.bus.security import world_members
from pushwatch.bus.team_acl import robot_entries, with_team
from tests.bus.teams_world import team_keys, two_teams
from tests.deploy.procs import DEPLOY

RUN = "r7"
MEMBERS = world_members(two_teams())
TEMPLATES = (DEPLOY / "router-secured.json5", DEPLOY / "mtls" / "router.json5")


def rule_keys(text: str) -> dict[str, list[str]]:
    """Every rule's key expressions, by rule id."""
    found = re.finditer(
        r'\{ id: "(\w+)", permission: "allow",.*?key_exprs: \[(.*?)\] \}', text, re.S
    )
    return {m.group(1): re.findall(r'"([^"]+)"', m.group(2)) for m in found}


def policy_rules(text: str, identity: str) -> list[str]:
    found = re.search(
        rf'\{{ id: "{identity}", subjects: \["{identity}"\],\s*rules: \[(.*?)\] \}}', text, re.S
    )
    assert found is not None, identity
    return re.findall(r'"([^"]+)"', found.group(1))


def robots(team: str) -> list[str]:
    return [m.id for m in MEMBERS if m.team == team]


def test_the_members_carry_their_team() -> None:
    assert [(m.id, m.team) for m in MEMBERS] == [
        (f"{t}_{r}", t) for t in "ab" for r in ("watcher", "pusher_l", "pusher_r")
    ]


@pytest.mark.parametrize("template", TEMPLATES, ids=["secured", "mtls"])
def test_no_robot_rule_reaches_another_teams_keys(template: object) -> None:
    text = with_team(DEPLOY.joinpath(str(template)).read_text(), MEMBERS)
    rules = rule_keys(text)
    for member in MEMBERS:
        other = "b" if member.team == "a" else "a"
        theirs = team_keys(RunKeys(RUN, other), robots(other))
        names = policy_rules(text, member.id)
        # subscribers_known (every key, egress of subscriber declarations only) carries no data
        exprs = [e for name in names if name != "subscribers_known" for e in rules[name]]
        assert [(e, k) for e in exprs for k in theirs if matches(e, k)] == [], member.id
        own = RunKeys(RUN, member.team)
        for key in (own.command(member.id), own.clock, own.pose(member.id), own.alive(SIMULATOR)):
            assert any(matches(e, key) for e in exprs), (member.id, key)
        mate = next(r for r in robots(member.team) if r != member.id)
        assert any(matches(e, own.state(mate)) for e in exprs)
        assert any(matches(e, own.role_award(mate)) for e in exprs)
        assert not any(matches(e, own.truth) for e in exprs)


@pytest.mark.parametrize("template", TEMPLATES, ids=["secured", "mtls"])
def test_the_simulator_recorder_and_viewer_span_the_teams(template: object) -> None:
    text = with_team(DEPLOY.joinpath(str(template)).read_text(), MEMBERS)
    rules = rule_keys(text)
    sim = [e for name in policy_rules(text, "sim") for e in rules[name]]
    for team in "ab":
        keys = RunKeys(RUN, team)
        for key in (
            keys.clock,
            keys.truth,
            keys.pose(f"{team}_watcher"),
            keys.command(f"{team}_pusher_l"),
            keys.alive(SIMULATOR),
            keys.alive(f"{team}_watcher"),
            keys.role_award(f"{team}_watcher"),
        ):
            assert any(matches(e, key) for e in sim), key
        for service in ("recorder", "viewer"):
            heard = [e for name in policy_rules(text, service) for e in rules[name]]
            assert any(matches(e, keys.alive(f"{team}_watcher")) for e in heard)


def test_a_one_team_profile_is_unchanged_by_the_team_field() -> None:
    from pushwatch.bus.security import LEGACY_MEMBERS

    entries = robot_entries(LEGACY_MEMBERS)
    assert "team_" not in entries["rules"] and "/team/" not in entries["rules"]
