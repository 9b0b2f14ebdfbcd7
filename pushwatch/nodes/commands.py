"""The nodes' command lines, and each node's life from its arguments.

A node learns its run from its command line, whether it is a process of its own (`pushwatch
sim ...`, `pushwatch agent pusher_l ...`, `pushwatch record ...`) or one of the nodes of a
composed run: the launcher writes the same argv for both placements, and here it becomes the
node's :data:`~pushwatch.bus.process.Body` — with a session of its own, or a Bus over the
session the composed run shares.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from bus_schemas.keys import VIEW
from pushwatch.bus import process

# Each node's modules are imported where its command is built or run, not here: a process
# started for one node (`pushwatch agent ...`) then loads that node only.


def add_node_commands(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], only: str | None = None
) -> None:
    """The `sim`, `agent`, `record` and `view` sub-commands (with ``only``, that one)."""
    if only in (None, "sim"):
        from pushwatch.nodes import simulator

        simulator.add_arguments(sub.add_parser("sim", help="the simulator process alone"))
    if only in (None, "agent"):
        from pushwatch.nodes import agent_shell

        one = sub.add_parser("agent", help="one robot's agent process alone")
        one.add_argument(
            "robot", type=agent_shell.robot_id, help="the robot's id in the scenario's team"
        )
        agent_shell.add_arguments(one)
    if only in (None, "record"):
        from pushwatch.nodes import recorder

        recorder.add_arguments(sub.add_parser("record", help="record a run's messages to MCAP"))
    if only in (None, "view"):
        from pushwatch.nodes import view

        view.add_arguments(
            sub.add_parser(
                "view", help="serve a run live to Foxglove (WebSocket, ws://localhost:8765)"
            )
        )


def parse(argv: Sequence[str]) -> argparse.Namespace:
    """A node's argv (after ``pushwatch``) as its own process would parse it."""
    parser = argparse.ArgumentParser(prog="pushwatch", exit_on_error=False)
    add_node_commands(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(list(argv))


def body(args: argparse.Namespace, opener: process.BusOpener = process.own_bus) -> process.Body:
    """The node's life; ConfigError (one line) if its configuration is unusable."""
    if args.command == "sim":
        from pushwatch.nodes import simulator

        return simulator.body(args, opener)
    if args.command == "record":
        from pushwatch.nodes import recorder

        return recorder.body(args, opener)
    if args.command == "view":
        from pushwatch.nodes import view

        return view.body(args, opener)
    from pushwatch.nodes import agent

    return agent.body(args, opener)


def name_of(args: argparse.Namespace) -> str:
    """The node's process name (the one its liveliness token carries)."""
    if args.command == "sim":
        return "sim"
    if args.command == "record":
        return "recorder"
    if args.command == "view":
        return VIEW
    return str(args.robot)
