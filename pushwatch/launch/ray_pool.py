"""Campaign runs as Ray tasks on a running Ray cluster: the pool beyond one machine.

Ray schedules; we write no scheduler. Each run is one task that needs one CPU, so a node never
runs more runs at once than it has CPUs, and the task calls the same
:func:`~pushwatch.launch.workers.run_in_this_process` a local warm worker calls, in Ray's
worker processes (reused from task to task: warm, like the local pool's).

Nodes share no filesystem with the driver: a run's input files travel with it and its
recording comes back as bytes, written on the driver where the spec asked for it
(pushwatch/launch/shipping.py). Every node needs the same pushwatch, Python and libraries as
the driver; a node that differs refuses its runs with one line naming what differs.

This is the only module that imports ray, and only when a Ray pool is opened: the base install
runs without it (`pip install 'pushwatch[cluster]'` adds it).
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from typing import IO, Any
from urllib.parse import urlsplit

from pushwatch.launch.shipping import Packed, land, pack, run_parcel
from pushwatch.launch.spec import RunSpec
from pushwatch.launch.workers import PoolError, Result

CONNECT_TIMEOUT_S = 5.0
# A task lost with its node or worker is run again: runs are deterministic, a retry gives the
# same result. A run's own failure is a result, never an exception, so it is never retried.
TASK_RETRIES = 2


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise PoolError(
            "--ray needs Ray, which is not installed: pip install 'pushwatch[cluster]'"
        ) from None
    return ray


def _one_line(err: BaseException) -> str:
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    return (lines[0] if lines else type(err).__name__)[:600]


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """PoolError unless HOST:PORT (or ray://HOST:PORT) takes a TCP connection.

    ray.init waits minutes for an address where nobody answers; this says so in seconds.
    ``auto`` and other forms are left to ray.init, which fails fast on them."""
    parts = urlsplit(address if "://" in address else f"//{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:  # a port that is not a number
        raise PoolError(f"--ray {address}: expected auto, HOST:PORT or ray://HOST:PORT") from None
    if parts.scheme not in ("", "ray") or host is None or port is None:
        return
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as err:
        why = "no answer" if isinstance(err, TimeoutError) else (err.strerror or str(err))
        raise PoolError(f"cannot reach the Ray cluster at {address}: {why}") from None


@contextlib.contextmanager
def _stderr_held() -> Iterator[IO[bytes]]:
    """File descriptor 2 into a file while connecting: Ray's C++ client logs there before its
    logging starts (a refused token, say), beside the error we make one line of."""
    with tempfile.TemporaryFile() as held:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(held.fileno(), 2)
        try:
            yield held
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def _connect(ray: Any, address: str) -> None:
    with _stderr_held() as held:
        try:
            ray.init(
                address=address,
                namespace="pushwatch",
                logging_level=logging.ERROR,
                log_to_driver=False,  # a run's messages come back with its result
            )
        except Exception as err:  # ConnectionError, AuthenticationError, ValueError, ...
            why = _one_line(err)
            raise PoolError(f"cannot connect to the Ray cluster at {address}: {why}") from None
        held.seek(0)
        said = held.read()
    if said:  # connected: what Ray said was meant for the user
        sys.stderr.buffer.write(said)
        sys.stderr.flush()


class RayPool:
    """Runs as tasks on the Ray cluster at ``address``; :meth:`run` blocks until its run is
    done and may be called from many threads at once (each call is one task in flight)."""

    def __init__(self, address: str) -> None:
        ray = _import_ray()
        check_reachable(address)
        _connect(ray, address)
        self._ray = ray
        self.cpus = int(ray.cluster_resources().get("CPU", 0))
        if self.cpus < 1:
            ray.shutdown()
            raise PoolError(f"the Ray cluster at {address} has no CPUs for runs")
        self._task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(run_parcel)
        self._in_flight: set[Any] = set()
        self._lock = threading.Lock()

    def run(self, spec: RunSpec) -> Result:
        packed = pack(spec)
        if not isinstance(packed, Packed):  # the answer already (a bad destination)
            return packed
        started = time.monotonic()
        ref = self._task.remote(packed.parcel)
        with self._lock:
            self._in_flight.add(ref)
        try:
            returned = self._ray.get(ref)
        except self._ray.exceptions.RayError as err:  # the task, its worker or its node lost
            return None, "", f"ray: {_one_line(err)}\n", time.monotonic() - started
        finally:
            with self._lock:
                self._in_flight.discard(ref)
        return land(returned, packed.landing)

    def abort(self) -> None:
        """Cancel what is still in flight (SIGTERM, Ctrl-C)."""
        with self._lock:
            left = list(self._in_flight)
        for ref in left:
            self._ray.cancel(ref, force=True)

    def close(self) -> None:
        """Cancel what is still in flight (Ctrl-C) and leave the cluster; it keeps running."""
        self.abort()
        self._ray.shutdown()

    def __enter__(self) -> RayPool:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
