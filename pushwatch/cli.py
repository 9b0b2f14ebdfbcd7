"""The `pushwatch` command: one sub-command per process or tool."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

NODE_COMMANDS = ("sim", "agent", "record", "view")  # pushwatch/nodes/commands.py builds these


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole command line, or with ``only`` the one sub-command it names (and
    ``--version``): a process started as ``pushwatch agent pusher_l ...`` then imports its
    own node's modules, not every command's (the recorder's MCAP, the hunt, the analysis):
    ≈ 0.1 s of CPU less in each of a run's processes."""
    parser = argparse.ArgumentParser(prog="pushwatch", description=__doc__)
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", required=True)

    def wanted(*names: str) -> bool:
        return only is None or only in names

    if wanted("run"):
        from pushwatch.launch import launcher

        launcher.add_arguments(sub.add_parser("run", help="run a scenario as separate processes"))
    if wanted(*NODE_COMMANDS):
        from pushwatch.nodes.commands import add_node_commands

        add_node_commands(sub, only=only)
    if wanted("scenarios"):
        sub.add_parser("scenarios", help="list the shipped scenarios, one line each")
    if wanted("plans"):
        sub.add_parser("plans", help="list the shipped fault plans, one line each")
    if wanted("info"):
        info = sub.add_parser("info", help="per-channel counts, rates and gaps of a recording")
        info.add_argument("file", metavar="FILE.mcap")
        info.add_argument("--json", action="store_true")
    if wanted("replay"):
        from pushwatch.recording import replay

        replay.add_arguments(sub.add_parser("replay", help="republish a recording onto Zenoh"))
    if wanted("analyze"):
        analyze = sub.add_parser("analyze", help="figures, metrics and animation from a recording")
        analyze.add_argument("file", metavar="FILE.mcap")
        analyze.add_argument("--out", metavar="DIR", help="default: <recording stem>_analysis/")
        analyze.add_argument("--json", action="store_true", help="one JSON object as the last line")
        analyze.add_argument("--no-animation", action="store_true", help="skip the GIF")
    if wanted("sweep"):
        from pushwatch.launch import sweep

        sweep.add_arguments(
            sub.add_parser("sweep", help="robustness sweep over fault levels and seeds")
        )
    if wanted("hunt"):
        from pushwatch.hunt import command as hunt

        hunt.add_arguments(
            sub.add_parser("hunt", help="random fault plans (and worlds), invariants, shrinking")
        )
    if wanted("resim"):
        from pushwatch.analysis import resim

        resim.add_arguments(sub.add_parser("resim", help="re-run a recording's world and compare"))
    if wanted("recover"):
        recover = sub.add_parser("recover", help="rebuild a recording whose writer was killed")
        recover.add_argument("file", metavar="FILE.mcap")
        recover.add_argument("-o", "--output", metavar="DST.mcap")
    if wanted("deploy"):
        deploy = sub.add_parser(
            "deploy", help="the deployment assets (router profiles, units, ...)"
        )
        deploy_sub = deploy.add_subparsers(dest="deploy_command", required=True)
        deploy_init = deploy_sub.add_parser(
            "init", help="copy deploy/ (as in the repository) to DIR"
        )
        deploy_init.add_argument("dir", metavar="DIR")
        deploy_init.add_argument("--force", action="store_true", help="overwrite files in DIR")
    if wanted("router"):
        router = sub.add_parser(
            "router", help="run Zenoh's router in this process (no zenohd needed)"
        )
        router.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
        router.add_argument("--zenoh-config", metavar="FILE")
    return parser


class _VersionAction(argparse.Action):
    """``--version``, looked up only when asked: importlib.metadata costs ≈ 80 ms of start-up
    (it parses the installed packages' metadata), and every process of a run parses a command
    line."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(
            option_strings, dest, nargs=0, default=argparse.SUPPRESS,
            help="show the program's version number and exit",
        )  # fmt: skip

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: object,
        option_string: str | None = None,
    ) -> None:
        print(f"pushwatch {_version()}")  # stdout, as argparse's own version action
        parser.exit()


def _command_named(argv: Sequence[str]) -> str | None:
    """The sub-command ``argv`` names, if it is one we have (else the whole parser is built, so
    that errors and help list every command)."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in _COMMANDS else None


_COMMANDS = (
    "run", *NODE_COMMANDS, "scenarios", "plans", "info", "replay", "analyze", "sweep", "hunt",
    "resim", "recover", "deploy", "router",
)  # fmt: skip


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pushwatch")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def _list_shipped(kind: str) -> int:
    """``name  description`` per shipped scenario or fault plan, names aligned."""
    if kind == "scenarios":
        from bus_schemas import scenario as shipped
    else:
        from pushwatch.faults import plan as shipped  # type: ignore[no-redef]

    rows = [(name, shipped.load(name).description) for name in shipped.builtin_names()]
    width = max((len(name) for name, _ in rows), default=0)
    for name, description in rows:
        print(f"{name:<{width}}  {description}".rstrip())
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    given = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(_command_named(given)).parse_args(given)
    from pushwatch.launch.workers import PoolError

    try:
        return _dispatch(args)
    except PoolError as err:  # --ray without Ray, a cluster that cannot be reached
        print(f"pushwatch {args.command}: {err}", file=sys.stderr)
        return 2


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "run":
        from pushwatch.launch import launcher

        return launcher.main(args)
    if args.command == "sim":
        from pushwatch.nodes import simulator

        return simulator.main(args)
    if args.command == "agent":
        from pushwatch.nodes import agent

        return agent.main(args)
    if args.command in ("scenarios", "plans"):
        return _list_shipped(args.command)
    if args.command == "record":
        from pushwatch.nodes import recorder

        return recorder.main(args)
    if args.command == "view":
        from pushwatch.nodes import view

        return view.main(args)
    if args.command == "info":
        from pushwatch.recording import info_command

        return info_command(args.file, as_json=args.json)
    if args.command == "recover":
        from pushwatch.recording import recover_command

        return recover_command(args.file, args.output)
    if args.command == "replay":
        if args.view is not None:  # the replay and a view of it (a layer above recording)
            from pushwatch.launch import replay_view

            return replay_view.main(args)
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
    if args.command == "deploy":
        from pushwatch.assets import init_command

        return init_command(args.dir, force=args.force)
    if args.command == "router":
        from pushwatch.nodes.router import main as router_main

        return router_main(args)
    return 2


if __name__ == "__main__":
    sys.exit(main())
