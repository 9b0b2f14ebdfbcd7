"""`pushwatch agent <id> SCENARIO`: the agent of one robot of the scenario's team.

Robots are generic: the shell that runs follows from the role the robot acts in
(agent_shell.acting_role): the watcher shell for ``watcher``, the pusher shell for
``pusher_1`` (the left) and ``pusher_2`` (the right), the spare shell for ``spare``. In a
table-form scenario the robots are ``watcher``, ``pusher_l`` and ``pusher_r`` holding those
roles, so `pushwatch agent pusher_l paper_static` runs what it always ran.
"""

from __future__ import annotations

import argparse
import sys

from bus_schemas.files import ConfigError
from bus_schemas.roles import WATCHER_ROLE, pusher_index
from bus_schemas.scenario import load_agent_view
from pushwatch.bus import process
from pushwatch.nodes import pusher, spare, watcher
from pushwatch.nodes.agent_shell import acting_role, crew_of, is_spare, side_of


def body(args: argparse.Namespace, opener: process.BusOpener = process.own_bus) -> process.Body:
    """The agent's life for these arguments; ConfigError (one line) if they are unusable."""
    view = load_agent_view(args.scenario)
    crew = crew_of(view, args.robot, args.gone)
    role = acting_role(crew)
    if role == WATCHER_ROLE:
        return watcher.body(args, view, crew, opener)
    if pusher_index(role) is not None:
        return pusher.body(args, view, crew, side_of(role), opener)
    assert is_spare(role), role  # scenario_checks admits no other role (k = 2)
    return spare.body(args, view, crew, opener)


def main(args: argparse.Namespace) -> int:
    try:
        life = body(args)
    except ConfigError as err:
        print(f"pushwatch agent {args.robot}: {err}", file=sys.stderr)
        return 2
    return process.run(life, args.parent_pid)
