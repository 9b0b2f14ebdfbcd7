"""The robots' part of the secured router's access-control list, made from a team (issue 14).

Every robot is an identity of its own (a user of the user/password profile, a certificate's
common name in the mutual-TLS one), whatever its id and capabilities — the table form's
watcher and two pushers, a scenario's spares, any ``[[robots]]``. Each may

* publish only its own keys: ``agent/<id>/role/*`` (its bids, awards, renewals: the auction),
  ``agent/<id>/cmd``, ``agent/<id>/state``, ``events/<id>``, and ``agent/<id>/perception``
  when it can watch; and hold its own liveliness token ``alive/<id>``;
* read its own sensors (``sim/<id>/*``), every other robot's state, and the perception of every
  other robot able to watch: what its process subscribes to, whichever role it comes to hold
  (pushwatch/nodes/robot.py subscribes to all of it at start, so that a change of role never
  waits for a subscription). Never ground truth, never another robot's sensors.

In a run of several teams (a scenario's ``[[teams]]``) a robot's keys are under its team's
prefix (``pushwatch/*/team/<name>/…``, bus_schemas/keys.py) and so are its rules: it publishes
and reads only there, and hears only its own team's robots. The rules the templates share
(the clock, the liveliness tokens, the role messages; SHARED_RULES) are for the one-team
prefix; each team gets its own copy of them (``team_<name>_…``) among the robots' entries,
so that no robot of one team may subscribe to anything of another.

The router templates (deploy/router-secured.json5, deploy/mtls/router.json5) hold the rules
that do not depend on the team, and between the marker lines ``// >>> robot rules`` … ``// <<<``
(and likewise ``robot subjects``, ``robot policies``) the robots' entries: as shipped, those of
the table form's team, which :func:`robot_entries` makes for it (a test keeps them equal); the
install command replaces them with the scenario's (pushwatch/bus/security.py).
Standard library only: text in, text out.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

# The rules every robot's policy starts with (defined in the templates, not per robot).
SHARED_RULES = (
    "subscribers_known", "alive_watch", "alive_receive", "clock_subscribe", "clock_receive",
    "roles_subscribe", "roles_receive",
)  # fmt: skip
SECTIONS = ("rules", "subjects", "policies")
_MARKED = re.compile(
    r"(?P<head>[ ]*// >>> robot (?P<section>\w+)\n).*?(?P<tail>[ ]*// <<<\n)", re.S
)
_WIDTH = 104
_INDENT = " " * 6
_KEYS_INDENT = " " * 8


class TemplateError(ValueError):
    """A router template without the robots' marker lines; the message says which."""


@dataclass(frozen=True, slots=True)
class Member:
    """One robot of the team as the ACL sees it."""

    id: str
    capabilities: frozenset[str]
    team: str = ""  # its team's name in a run of several teams; "" the one team's

    @property
    def watches(self) -> bool:
        return "watch" in self.capabilities

    @property
    def prefix(self) -> str:
        """Its keys' prefix, with any run id: ``pushwatch/*`` or ``pushwatch/*/team/<name>``."""
        return "pushwatch/*" + (f"/team/{self.team}" if self.team else "")


def _keys(name: str, exprs: Sequence[str]) -> str:
    """``key_exprs: [...]`` wrapped as the templates write it."""
    head = f"{_KEYS_INDENT}{name}: ["
    lines, line = [], head
    for i, expr in enumerate(exprs):
        item = f'"{expr}"' + (", " if i < len(exprs) - 1 else "")
        if len(line) + len(item.rstrip()) > _WIDTH and line != head:
            lines.append(line.rstrip())
            line = " " * len(head)
        line += item
    lines.append(line + "] },")
    return "\n".join(lines)


def _rule(rule_id: str, flow: str, message: str, exprs: Sequence[str]) -> str:
    first = (
        f'{_INDENT}{{ id: "{rule_id}", permission: "allow", flows: ["{flow}"], '
        f'messages: ["{message}"],'
    )
    return first + "\n" + _keys("key_exprs", exprs)


def _rules(robot: Member, team: Sequence[Member]) -> str:
    me, at = robot.id, robot.prefix
    own = [f"{at}/agent/{me}/role/*", f"{at}/agent/{me}/cmd"]
    own.append(f"{at}/agent/{me}/state")
    if robot.watches:
        own.append(f"{at}/agent/{me}/perception")
    own.append(f"{at}/events/{me}")
    others = [r for r in team if r.id != me and r.team == robot.team]
    reads = [f"{at}/sim/{me}/*"]
    reads += [f"{at}/agent/{r.id}/state" for r in others]
    reads += [f"{at}/agent/{r.id}/perception" for r in others if r.watches]
    can = " and ".join(sorted(robot.capabilities))
    said = "commands, state, role messages, events" + (", perception" if robot.watches else "")
    heard = [f"{_INDENT}//      reads its own sensors and every other robot's state"]
    if any(r.watches for r in others):
        heard = [
            heard[0] + ",",
            f"{_INDENT}//      the perception of every other robot able to watch",
        ]
    return "\n".join(
        (
            f"{_INDENT}// ---- {me} (can {can}): publishes its own {said};",
            *heard,
            _rule(f"{me}_publish", "ingress", "put", own),
            _rule(f"{me}_token", "ingress", "liveliness_token", [f"{at}/alive/{me}"]),
            _rule(f"{me}_subscribe", "ingress", "declare_subscriber", reads),
            _rule(f"{me}_receive", "egress", "put", reads),
        )
    )


def _team_shared(team: str) -> tuple[str, ...]:
    """SHARED_RULES for team ``team``: its copies, or the templates' own for the one team."""
    if not team:
        return SHARED_RULES
    return (SHARED_RULES[0], *(f"team_{team}_{rule}" for rule in SHARED_RULES[1:]))


def _team_shared_rules(team: str) -> str:
    """The rules of SHARED_RULES (but subscribers_known: any subscriber, no keys of its own)
    under team ``team``'s prefix, as the templates define them for the one team's."""
    at = f"pushwatch/*/team/{team}"
    alive, clock, roles = [f"{at}/alive/*"], [f"{at}/sim/clock"], [f"{at}/agent/*/role/*"]
    name = _team_shared(team)
    return "\n".join(
        (
            f"{_INDENT}// ---- team {team}: its robots' clock, liveliness and role messages",
            _rule(name[1], "ingress", "declare_liveliness_subscriber", alive),
            _rule(name[2], "egress", "liveliness_token", alive),
            _rule(name[3], "ingress", "declare_subscriber", clock),
            _rule(name[4], "egress", "put", clock),
            _rule(name[5], "ingress", "declare_subscriber", roles),
            _rule(name[6], "egress", "put", roles),
        )
    )


def _policy(robot: Member) -> str:
    me = robot.id
    rules = [*_team_shared(robot.team), f"{me}_publish", f"{me}_token"]
    rules += [f"{me}_subscribe", f"{me}_receive"]
    return f'{_INDENT}{{ id: "{me}", subjects: ["{me}"],\n' + _keys("rules", rules)


def _teams(team: Sequence[Member]) -> list[str]:
    """The named teams among the robots, in their order."""
    return list(dict.fromkeys(r.team for r in team if r.team))


def robot_entries(team: Sequence[Member], identity_field: str = "usernames") -> dict[str, str]:
    """The text between each pair of marker lines, by section (rules, subjects, policies);
    ``identity_field``: ``usernames`` (user/password) or ``cert_common_names`` (mTLS)."""
    return {
        "rules": "\n\n".join(
            [*(_team_shared_rules(name) for name in _teams(team)), *(_rules(r, team) for r in team)]
        )
        + "\n",
        "subjects": "".join(
            f'{_INDENT}{{ id: "{r.id}", {identity_field}: ["{r.id}"] }},\n' for r in team
        ),
        "policies": "".join(_policy(robot) + "\n" for robot in team),
    }


def marked_sections(template: str) -> dict[str, str]:
    """What stands between the marker lines of ``template``, by section."""
    return {mt.group("section"): mt.group(0)[len(mt.group("head")) : -len(mt.group("tail"))]
            for mt in _MARKED.finditer(template)}  # fmt: skip


def with_team(template: str, team: Sequence[Member], identity_field: str = "usernames") -> str:
    """``template`` with the robots' entries between its marker lines made for ``team``."""
    found = set(marked_sections(template))
    missing = [s for s in SECTIONS if s not in found]
    if missing:
        raise TemplateError(f"no '// >>> robot {missing[0]}' … '// <<<' lines to fill")
    entries = robot_entries(team, identity_field)

    def fill(mt: re.Match[str]) -> str:
        return mt.group("head") + entries[mt.group("section")] + mt.group("tail")

    return _MARKED.sub(fill, template)


__all__ = ["Member", "TemplateError", "marked_sections", "robot_entries", "with_team"]
