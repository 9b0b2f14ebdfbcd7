"""The composed placement: every node of a run in this one process, like ROS 2 composition.

The nodes are the same code as the separate processes, started from the same argv (the
launcher's ``child_commands``) — only the bus opener differs: each node gets a :class:`Bus` of
its own over ONE Zenoh session in router mode, which listens on the run's endpoint, so a
recorder, viewer or hand-started process attached to it sees the same keys and bytes. All nodes
run on the launcher's event loop: a put reaches a subscriber of the same session on the putting
thread, in microseconds, with no socket and no thread wake-up, which is the whole point (the
separate-process run's floor is thread wake-ups: README, Speed).

One session and one loop, not one per node: a session per node would route every message
through the router's socket again (≈ 100 µs instead of ≈ 3 µs) and bring its own runtime
threads onto two cores; a loop per node in threads would bring back the wake-ups.

Process faults act on a node as on a process: a kill cancels the node's task and undeclares
what its bus declared (its liveliness token vanishes for everyone, as a SIGKILL's does), a
restart starts a fresh node from the same argv with ``--first-tick``, a freeze holds the node's
inbox (it hears and does nothing) until it is resumed.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import resource
import sys
import time
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

from bus_schemas.files import ConfigError
from pushwatch.bus import process
from pushwatch.bus.zenoh_bus import Bus, BusError, SharedSession
from pushwatch.launch.restart_policy import agents_of, restart_argv
from pushwatch.nodes import commands

KILLED = -9  # what a SIGKILLed process's exit status reads as (Popen.returncode)
COMPOSED = "composed"  # the one process, in the per-process figures


@dataclass
class Node:
    name: str
    started_s: float = field(default_factory=time.monotonic)
    task: asyncio.Task[None] | None = None
    returncode: int | None = None  # as a process's exit status would read
    bus: Bus | None = None

    def done(self) -> bool:
        return self.task is None or self.task.done()

    def poll(self) -> int | None:
        """The node's exit status once it has ended, as a process's would read."""
        return self.returncode if self.done() else None


@dataclass
class NodeTeam:
    """The nodes of one composed run, started and stopped together (``launcher.Team``'s part
    for the separate processes)."""

    shared: SharedSession
    children: list[Node] = field(default_factory=list)
    retired: list[Node] = field(default_factory=list)
    argv: dict[str, list[str]] = field(default_factory=dict)
    frozen: set[str] = field(default_factory=set)
    # The process's CPU when this run began: a warm worker runs many, and getrusage counts all.
    cpu_at_start_s: float = field(default_factory=lambda: _process_cpu_s())

    def start(self, name: str, argv: list[str]) -> None:
        """Start a node from ``argv``, as its own process would be started."""
        self.argv.setdefault(name, argv)
        node = Node(name)
        node.task = asyncio.get_running_loop().create_task(self._life(node, argv), name=name)
        self.children.append(node)

    async def _life(self, node: Node, argv: list[str]) -> None:
        """The node's life, ending with the exit status its process would have had."""
        try:
            life = commands.body(commands.parse(argv), self._opener(node))
            node.returncode = await life() or 0
        except asyncio.CancelledError:
            node.returncode = KILLED
            raise
        except (ConfigError, BusError, argparse.ArgumentError) as err:
            print(f"pushwatch {node.name}: {err}", file=sys.stderr)  # bad input: one line
            node.returncode = 2
        except process.Failed as err:
            print(f"pushwatch {node.name}: {err}", file=sys.stderr)
            node.returncode = 1
        except Exception:  # a bug: say where, as the process would, and end this node only
            traceback.print_exc()
            node.returncode = 1

    def _opener(self, node: Node) -> process.BusOpener:
        @contextmanager
        def opener(_args: argparse.Namespace, loop: asyncio.AbstractEventLoop) -> Iterator[Bus]:
            with self.shared.bus(loop) as bus:
                node.bus = bus
                yield bus

        return opener

    def child(self, name: str) -> Node | None:
        return next((c for c in self.children if c.name == name), None)

    def kill(self, name: str) -> None:
        """As a crash: the node's bus goes at once (its token with it), its task is cancelled."""
        node = self.child(name)
        if node is None:
            return
        self.resume(name)
        if node.bus is not None:
            node.bus.close()
        if node.task is not None:
            node.task.cancel()
        self.children.remove(node)
        self.retired.append(node)

    def retire(self, node: Node) -> None:
        """A node whose end is no end of the run (the recorder): out of the team, kept."""
        if node in self.children:
            self.children.remove(node)
            self.retired.append(node)

    def restart(self, name: str, first_tick: int) -> None:
        if self.child(name) is None:
            running = {c.name for c in self.children}
            agents = agents_of(self.argv)
            self.start(name, restart_argv(self.argv[name], name, first_tick, running, agents))

    def freeze(self, name: str) -> None:
        node = self.child(name)
        if node is not None and node.bus is not None and not node.done():
            node.bus.hold()
            self.frozen.add(name)

    def resume(self, name: str) -> None:
        node = self.child(name)
        if node is not None and name in self.frozen:
            self.frozen.discard(name)
            if node.bus is not None:
                node.bus.release()

    def exited(self) -> list[Node]:
        return [c for c in self.children if c.done()]

    async def finish(self, grace_s: float) -> None:
        """Let every node end by itself within ``grace_s``, then cancel what is left."""
        for name in list(self.frozen):
            self.resume(name)
        tasks = [c.task for c in self.children if c.task is not None and not c.task.done()]
        if tasks:
            await asyncio.wait(tasks, timeout=grace_s)
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task

    def peak_rss_mb(self) -> dict[str, float | None]:
        """The one process's peak (the launcher included: it is the same process; on a warm
        worker, the peak of every run it has held so far)."""
        return {COMPOSED: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}

    def cpu_s(self) -> dict[str, float | None]:
        """This run's CPU: the process's since the team was made (a warm worker's earlier runs
        are not this run's)."""
        return {COMPOSED: _process_cpu_s() - self.cpu_at_start_s}


def _process_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime
