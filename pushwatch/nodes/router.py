"""`pushwatch router`: Zenoh's router running in-process, for machines without zenohd."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from pushwatch.bus.zenoh_bus import BusError, open_router

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


def main(args: argparse.Namespace) -> int:
    listen = args.listen or ([] if args.zenoh_config else [DEFAULT_LISTEN])
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        with open_router(listen, config_file=args.zenoh_config):
            print(
                f"pushwatch router listening on {', '.join(listen) or args.zenoh_config}",
                file=sys.stderr,
            )
            while not stop.wait(0.5):
                pass
    except BusError as err:
        print(f"pushwatch router: {err}", file=sys.stderr)
        return 2
    return 0
