"""Where a command's human output goes, and how wide it may be.

Two conventions of command-line tools that pipelines rely on:

* with ``--json`` the standard output carries JSON only (``pushwatch run X --json | jq``): the
  human tables go to the standard error instead;
* a table printed to a pipe or a file is never wrapped or cut to a terminal's width (rich's
  default is 80 columns when it cannot ask a terminal), so ``grep`` finds whole topic names.
"""

from __future__ import annotations

from rich.console import Console

# Wide enough that no table of ours is ever folded; rich tables only take the width they need.
UNBOUNDED_WIDTH = 100_000


def human_console(*, json_on_stdout: bool = False) -> Console:
    """The console for tables and notes meant for a person."""
    probe = Console(stderr=json_on_stdout, highlight=False)
    if probe.is_terminal:
        return probe
    return Console(stderr=json_on_stdout, highlight=False, width=UNBOUNDED_WIDTH)
