"""A campaign's driver in miniature, for the cluster tests: RunSpecs in, Results out.

``python -m tests.cluster.drive SPECS.json [--ray ADDRESS] [--jobs J]`` runs every spec of
the JSON list on the pool those options open (the same add_pool_arguments / open_pool as
`sweep` and `hunt`), as many at once as ``--jobs`` says, and prints their Results as one JSON
list in the specs' order. It exists because the driver of a test cluster must run inside the
head's network namespace, in a process of its own.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import msgspec

from pushwatch.launch.spec import RunSpec
from pushwatch.launch.workers import PoolError, add_pool_arguments, open_pool


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="drive")
    parser.add_argument("specs", type=Path)
    add_pool_arguments(parser)
    args = parser.parse_args(argv)
    specs = msgspec.json.decode(args.specs.read_bytes(), type=list[RunSpec])
    try:
        pool = open_pool(args)
    except PoolError as err:
        print(f"drive: {err}", file=sys.stderr)
        return 2
    try:
        with ThreadPoolExecutor(args.jobs) as threads:
            results = list(threads.map(pool.run, specs))
    finally:
        pool.close()
    print(msgspec.json.encode(results).decode())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
