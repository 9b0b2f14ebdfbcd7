"""Test-only switches: a deliberately weakened team, for tests of the fault hunt.

The hunt must be shown to find and shrink a failure it is known to have. The shipped strategy
is meant to have none, so a test disables one of its fail safes. This is the only way to, and
it is reachable only through an environment variable whose name says what it is: no scenario
field, command-line option or fault plan can weaken the team, and a weakened node says so on
stderr when it starts.

    PUSHWATCH_TEST_ONLY_WEAKEN=box_lost   the pushers do not stop when they have lost the box
    PUSHWATCH_TEST_ONLY_WEAKEN=agreement  each pusher decides from its own newest perception,
                                          not the one both hold (comma-separate several)

A warm worker reads it once per run from its own environment (inherited from whoever started
the pool), so a hunt started with it set runs every case weakened, and the failures it keeps
say so in their repro.sh.
"""

from __future__ import annotations

import os
import sys

WEAKEN_ENV = "PUSHWATCH_TEST_ONLY_WEAKEN"
FAILSAFES = ("box_lost", "agreement")


class WeakenError(ValueError):
    """The variable names a fail safe that does not exist."""


def disabled_failsafes(environ: dict[str, str] | None = None) -> frozenset[str]:
    """The fail safes the environment disables (none unless ``WEAKEN_ENV`` is set)."""
    env = os.environ if environ is None else environ
    names = frozenset(n.strip() for n in env.get(WEAKEN_ENV, "").split(",") if n.strip())
    unknown = sorted(names - set(FAILSAFES))
    if unknown:
        raise WeakenError(
            f"{WEAKEN_ENV}: unknown fail safe {', '.join(unknown)} (known: {', '.join(FAILSAFES)})"
        )
    return names


def warn_if_weakened(process: str, disabled: frozenset[str]) -> None:
    if disabled:
        print(
            f"{process}: TEST ONLY: fail safe disabled ({', '.join(sorted(disabled))}) "
            f"by {WEAKEN_ENV}",
            file=sys.stderr,
        )
