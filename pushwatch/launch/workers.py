"""Warm workers: many runs back to back in processes that keep what they can.

A worker is a fresh interpreter (spawned, never forked: no Zenoh session may be inherited)
that imports pushwatch once and then runs composed runs one after the other — no interpreter
start, no imports, no child processes per run. Each run opens its own router session on its
own loopback port and closes it again (2 ms: cheaper than proving a shared one clean), has its
own run id, seeds and fault engines; nothing of one run reaches the next (tested: a run after
50 others records the same payloads as a fresh process).

The pool is Python's ProcessPoolExecutor: the local pool DESIGN.md asks for, no scheduler of
our own. A run that hangs is ended by its own lockstep deadline; the pool cannot kill one run
without its worker.

**No worker outlives its parent.** Each worker watches the pipe multiprocessing's spawn gives
every child (``parent_process().sentinel``: readable once the parent is gone, however it died,
SIGKILL included) and ends at once when it fires; where there is none, it polls its parent
PID every 0.5 s. *Choice:* not ``PR_SET_PDEATHSIG``: it fires when the *thread* that started
the child ends, and the executor starts workers from whichever thread submits a run (the hunt's
short-lived case threads), so it would kill healthy workers. The commands that own a pool
(sweep, hunt) turn SIGTERM and SIGINT into :class:`Interrupted` after killing the workers
(:func:`interrupts_abort`): a run cut short has nothing to hand back, and a worker that finished
it would report a verdict of a run that was stopped. The multiprocessing resource tracker ends
by itself when the last process holding its pipe (parent and workers) is gone.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import multiprocessing
import multiprocessing.connection
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from types import FrameType
from typing import Protocol

import msgspec

from pushwatch.argtypes import positive_count
from pushwatch.launch.report import encode_report
from pushwatch.launch.spec import RunSpec

# What a run in a worker hands back, as a separate process would: exit code, stdout (the
# report's JSON line, if any), stderr, wall seconds.
Result = tuple[int | None, str, str, float]

_SPEC = msgspec.json.Decoder(RunSpec)


PARENT_POLL_S = 0.5  # the fallback's period (as the nodes' own parent check)
PARENT_GONE_EXIT = 143  # a worker whose parent went ends as if SIGTERMed


def _warm_up() -> None:
    """In each worker, once: end with the parent, then import everything a run imports."""
    end_with_parent()
    from pushwatch.launch import composed, launcher  # noqa: F401
    from pushwatch.nodes import commands  # noqa: F401


def end_with_parent() -> None:
    """From now on this process ends (os._exit, nothing to clean: a worker's runs hold no
    children, and the OS closes its sockets) as soon as its parent is gone."""
    parent = multiprocessing.parent_process()
    sentinel = None if parent is None else parent.sentinel
    watch = (
        (lambda: _wait_for_sentinel(sentinel))
        if sentinel is not None
        else (lambda: _poll_parent(os.getppid()))
    )
    threading.Thread(target=watch, name="end-with-parent", daemon=True).start()


def _wait_for_sentinel(sentinel: int) -> None:
    multiprocessing.connection.wait([sentinel])
    os._exit(PARENT_GONE_EXIT)


def _poll_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(PARENT_GONE_EXIT)


def run_in_this_process(spec_json: bytes) -> Result:
    """One run here, its output captured: what `pushwatch run` would have printed."""
    from pushwatch.launch.launcher import execute

    spec = msgspec.structs.replace(_SPEC.decode(spec_json), progress=False)
    err = io.StringIO()
    started = time.monotonic()
    with contextlib.redirect_stderr(err):
        code, report = execute(spec)
    out = "" if report is None else encode_report(report) + "\n"
    return code, out, err.getvalue(), time.monotonic() - started


class Pool(Protocol):
    """Where many runs go: :meth:`run` blocks until its run is done and may be called from
    several threads at once. The local :class:`WarmPool` is one; a cluster's pool is another.
    Every pool hands back what a separate `pushwatch run` would have (:data:`Result`)."""

    def run(self, spec: RunSpec) -> Result: ...

    def abort(self) -> None:
        """End every run in flight now (called from a signal handler): their :meth:`run`
        calls raise instead of returning."""

    def close(self) -> None: ...


class PoolError(Exception):
    """The pool asked for cannot be opened (Ray not installed, the cluster not reachable); the
    message is one line for the user. The command line prints it and exits 2."""


class _Jobs(argparse.Action):
    """Stores J and notes that it was given: a cluster's pool sizes itself otherwise."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: object,
        option_string: str | None = None,
    ) -> None:
        setattr(namespace, self.dest, values)
        namespace.jobs_given = True


def add_pool_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that choose where a campaign's runs go (sweep and hunt share them)."""
    parser.add_argument(
        "--jobs",
        type=positive_count,
        action=_Jobs,
        default=os.cpu_count() or 1,
        metavar="J",
        help="runs at once (default: this machine's cores; with --ray, the cluster's CPUs)",
    )
    parser.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="run on the Ray cluster at ADDRESS (auto, HOST:PORT or ray://HOST:PORT, as "
        "ray.init takes it) instead of local workers; needs pip install 'pushwatch[cluster]'",
    )
    parser.set_defaults(jobs_given=False)


def open_pool(args: argparse.Namespace) -> Pool:
    """The pool those options ask for (:class:`PoolError` if it cannot be opened).

    With ``--ray`` and no ``--jobs``, ``args.jobs`` becomes the cluster's CPU count, so that a
    campaign keeps every CPU busy; a given J caps the runs in flight. Each run takes one CPU
    of the cluster, so more in flight than it has only wait in Ray's queue."""
    address = getattr(args, "ray", None)
    if not address:
        return WarmPool(args.jobs)
    from pushwatch.launch.ray_pool import RayPool

    pool = RayPool(address)
    if not getattr(args, "jobs_given", False):
        args.jobs = pool.cpus
    return pool


class WarmPool:
    """``workers`` warm worker processes; :meth:`run` blocks until its run is done (call it
    from as many threads as runs should go on at once)."""

    def __init__(self, workers: int) -> None:
        self._pool = ProcessPoolExecutor(
            max_workers=max(1, workers),
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_warm_up,
        )

    def run(self, spec: RunSpec) -> Result:
        return self._pool.submit(run_in_this_process, msgspec.json.encode(spec)).result()

    def abort(self) -> None:
        # SIGKILL: a worker's own signal handling (a composed run ends gracefully on SIGTERM)
        # would hand back the verdict of a run that was stopped. The executor then sees its
        # workers gone and fails the runs in flight (BrokenProcessPool). Its processes are
        # private, and there is no public way before Python 3.14 (terminate_workers).
        for proc in list(self._pool._processes.values()):
            if proc.pid is not None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(proc.pid, signal.SIGKILL)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> WarmPool:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGINT to a command that owns a pool, raised in its main thread (a
    KeyboardInterrupt, so the commands' Ctrl-C paths handle both); ``exit_code`` is the
    shell's 128 + signal number: 130 for SIGINT, 143 for SIGTERM."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.exit_code = 128 + signum


@contextlib.contextmanager
def interrupts_abort(*abort: Callable[[], None]) -> Iterator[None]:
    """Within: SIGTERM and SIGINT call each ``abort`` (a pool's, a runner's kill) and then
    raise :class:`Interrupted`; the previous handlers are back after."""

    def handler(signum: int, _frame: FrameType | None) -> None:
        for stop in abort:
            stop()
        raise Interrupted(signum)

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
