"""One robot's subscriptions, shared by the shells it runs one after the other.

An agent process changes its shell when its role changes (spare -> watcher, spare -> pusher,
holder -> spare). A subscription declared at that moment would miss what was published just
before it reached the router (in lockstep: the inputs of the very tick of the change, the
partner's state of the tick before): the run would depend on timing. So every key a shell of
this robot could read is subscribed once, when the process starts, and each new shell that
subscribes to a key gets the recent messages of that key handed to it first (the same bytes,
in the order they came), then the live ones. Only the shell now running hears anything: the
one it replaced no longer does.

Liveliness is not replayed: what it says lives in the robot's Membership, which the shells
share.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

from pushwatch.bus.zenoh_bus import Bus

Handler = Callable[[str, bytes], None]
AliveHandler = Callable[[str, bool], None]
RECENT = 64  # messages kept per subscription for a new shell: more than any tick buffer needs


class Fanout:
    """A Bus for the shells: ``subscribe`` and ``watch_alive`` go to the shell now running
    (``owner``); everything else is the robot's bus itself."""

    def __init__(self, bus: Bus) -> None:
        self._bus = bus
        self.owner: object | None = None
        self._handlers: dict[str, list[tuple[object, Handler]]] = {}
        self._recent: dict[str, deque[tuple[str, bytes]]] = {}
        self._alive: dict[str, list[tuple[object, AliveHandler]]] = {}
        self._replays: list[tuple[str, Handler]] = []

    def __getattr__(self, name: str) -> Any:  # put, loop, faults, settle, declare_alive, …
        return getattr(self._bus, name)

    def declare(self, key_expr: str) -> None:
        """Subscribe to ``key_expr`` now, for a shell that may come later."""
        if key_expr in self._handlers:
            return
        self._handlers[key_expr] = []
        self._recent[key_expr] = deque(maxlen=RECENT)

        def deliver(key: str, payload: bytes) -> None:
            self._recent[key_expr].append((key, payload))
            for owner, handler in tuple(self._handlers[key_expr]):
                if owner is self.owner:
                    handler(key, payload)

        self._bus.subscribe(key_expr, deliver)

    def subscribe(self, key_expr: str, handler: Handler) -> None:
        fresh = key_expr not in self._handlers
        self.declare(key_expr)
        self._handlers[key_expr].append((self.owner, handler))
        if not fresh:
            self._replays.append((key_expr, handler))

    def replay(self) -> None:
        """Hand each subscription made since the last call the recent messages of its key (a
        shell calls this once it is wired: nothing of its reaches it half wired)."""
        replays, self._replays = self._replays, []
        for key_expr, handler in replays:
            for key, payload in tuple(self._recent[key_expr]):
                handler(key, payload)

    def watch_alive(self, key_expr: str, handler: AliveHandler) -> None:
        if key_expr not in self._alive:
            self._alive[key_expr] = []

            def deliver(key: str, alive: bool) -> None:
                for owner, each in tuple(self._alive[key_expr]):
                    if owner is self.owner:
                        each(key, alive)

            self._bus.watch_alive(key_expr, deliver)
        self._alive[key_expr].append((self.owner, handler))
