"""The `pushwatch` command: one sub-command per process or tool."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from bus_schemas.keys import WATCHER


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pushwatch", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    from pushwatch.launch import launcher

    launcher.add_arguments(sub.add_parser("run", help="run a scenario as separate processes"))

    from pushwatch.nodes.commands import add_node_commands

    add_node_commands(sub)
    sub.add_parser("scenarios", help="list the shipped scenarios")
    info = sub.add_parser("info", help="per-channel counts, rates and gaps of a recording")
    info.add_argument("file", metavar="FILE.mcap")
    info.add_argument("--json", action="store_true")
    from pushwatch.recording import replay

    replay.add_arguments(sub.add_parser("replay", help="republish a recording onto Zenoh"))
    analyze = sub.add_parser("analyze", help="figures, metrics and animation from a recording")
    analyze.add_argument("file", metavar="FILE.mcap")
    analyze.add_argument("--out", metavar="DIR", help="default: <recording stem>_analysis/")
    analyze.add_argument("--json", action="store_true", help="one JSON object as the last line")
    analyze.add_argument("--no-animation", action="store_true", help="skip the GIF")

    from pushwatch.launch import sweep

    sweep.add_arguments(
        sub.add_parser("sweep", help="robustness sweep over fault levels and seeds")
    )

    from pushwatch.hunt import command as hunt

    hunt.add_arguments(
        sub.add_parser("hunt", help="random fault plans (and worlds), invariants, shrinking")
    )

    from pushwatch.analysis import resim

    resim.add_arguments(sub.add_parser("resim", help="re-run a recording's world and compare"))
    recover = sub.add_parser("recover", help="rebuild a recording whose writer was killed")
    recover.add_argument("file", metavar="FILE.mcap")
    recover.add_argument("-o", "--output", metavar="DST.mcap")

    router = sub.add_parser("router", help="run Zenoh's router in this process (no zenohd needed)")
    router.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    router.add_argument("--zenoh-config", metavar="FILE")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "run":
        from pushwatch.launch import launcher

        return launcher.main(args)
    if args.command == "sim":
        from pushwatch.nodes import simulator

        return simulator.main(args)
    if args.command == "agent":
        if args.robot == WATCHER:
            from pushwatch.nodes import watcher

            return watcher.main(args)
        from pushwatch.nodes import pusher

        return pusher.main(args, args.robot)
    if args.command == "scenarios":
        from bus_schemas.scenario import builtin_names

        print("\n".join(builtin_names()))
        return 0
    if args.command == "record":
        from pushwatch.nodes import recorder

        return recorder.main(args)
    if args.command == "info":
        from pushwatch.recording import info_command

        return info_command(args.file, as_json=args.json)
    if args.command == "recover":
        from pushwatch.recording import recover_command

        return recover_command(args.file, args.output)
    if args.command == "replay":
        from pushwatch.recording import replay

        return replay.main(args)
    if args.command == "analyze":
        from pushwatch.analysis.command import analyze_command

        return analyze_command(
            args.file, out_dir=args.out, as_json=args.json, animate=not args.no_animation
        )
    if args.command == "sweep":
        from pushwatch.launch import sweep

        return sweep.main(args)
    if args.command == "hunt":
        from pushwatch.hunt import command as hunt

        return hunt.main(args)
    if args.command == "resim":
        from pushwatch.analysis import resim

        return resim.main(args)
    if args.command == "router":
        from pushwatch.nodes.router import main as router_main

        return router_main(args)
    return 2


if __name__ == "__main__":
    sys.exit(main())
