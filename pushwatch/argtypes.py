"""argparse value types the commands share: a bad value gets argparse's one-line error."""

from __future__ import annotations

import argparse

from bus_schemas.keys import check_chunk


def port_number(text: str) -> int:
    """A TCP port, 0-65535 (0: any free one)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"not a port number: {value}")
    return value


def key_chunk(text: str) -> str:
    """One chunk of a Zenoh key (a run id, a process name): what bus_schemas.keys allows."""
    try:
        return check_chunk(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def positive_count(text: str) -> int:
    """A whole number >= 1 (runs, seeds, jobs)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError("must be >= 1")
    return value


def positive_number(text: str) -> float:
    """A number > 0 (a rate, a duration)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError("must be > 0")
    return value
