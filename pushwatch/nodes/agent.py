"""`pushwatch agent <id> SCENARIO`: the agent of one robot of the scenario's team.

Robots are generic: one process per robot (robot.py) whose shell follows the role it acts
in, tick by tick, as the role auction decides (role_seat.py): the watcher shell for
``watcher``, the pusher shell for ``pusher_1`` (the left) and ``pusher_2`` (the right), the
spare shell for none. In a table-form scenario the robots are ``watcher``, ``pusher_l`` and
``pusher_r`` holding those roles from the start, so `pushwatch agent pusher_l paper_static`
runs what it always ran.

In a scenario of several teams (``[[teams]]``) the robot's team is the one that lists its id:
it runs on that team's view of the scenario (AgentView.for_robot: its box, its robots, its
roles) and on that team's keys (``pushwatch/<run>/team/<name>/…``), the very code of a
one-team run, and so hears no other team.
"""

from __future__ import annotations

import argparse
import sys

from bus_schemas.files import ConfigError
from bus_schemas.scenario import load_agent_view
from pushwatch.bus import process
from pushwatch.nodes import robot
from pushwatch.nodes.agent_shell import crew_of


def body(args: argparse.Namespace, opener: process.BusOpener = process.own_bus) -> process.Body:
    """The agent's life for these arguments; ConfigError (one line) if they are unusable."""
    try:
        team, view = load_agent_view(args.scenario).for_robot(args.robot)
    except ValueError as err:
        raise ConfigError(f"{args.scenario}: {err}") from None
    return robot.body(args, view, crew_of(view, args.robot, args.gone), opener, team=team)


def main(args: argparse.Namespace) -> int:
    try:
        life = body(args)
    except ConfigError as err:
        print(f"pushwatch agent {args.robot}: {err}", file=sys.stderr)
        return 2
    return process.run(life, args.parent_pid)
