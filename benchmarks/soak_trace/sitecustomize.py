"""For `bench_soak.py --tracemalloc` only: every Python process of the run traces its heap.

Python imports ``sitecustomize`` at start-up from the path; the benchmark puts this folder first
on the run's PYTHONPATH (children inherit it), so each process — launcher, recorder, simulator,
agents — starts tracemalloc before anything else and writes a snapshot to
``$PUSHWATCH_SOAK_TRACE/<pid>-<seconds>.snap`` every ``$PUSHWATCH_SOAK_TRACE_PERIOD_S``
seconds. Comparing two of them says which Python lines hold the memory that grew; RSS growth
beyond it is native (Zenoh, pymunk, the allocator). Does nothing without the variable.
"""

from __future__ import annotations

import os

_FOLDER = os.environ.get("PUSHWATCH_SOAK_TRACE")

if _FOLDER:
    import threading
    import time
    import tracemalloc

    tracemalloc.start(int(os.environ.get("PUSHWATCH_SOAK_TRACE_FRAMES", "1")))
    _PERIOD_S = float(os.environ.get("PUSHWATCH_SOAK_TRACE_PERIOD_S", "30"))
    _STARTED = time.monotonic()

    def _dump_forever(folder: str) -> None:
        while True:
            time.sleep(_PERIOD_S)
            age = round(time.monotonic() - _STARTED)
            path = os.path.join(folder, f"{os.getpid()}-{age:06d}.snap")
            tracemalloc.take_snapshot().dump(path + ".part")
            os.replace(path + ".part", path)  # a reader never sees half a snapshot

    threading.Thread(target=_dump_forever, args=(_FOLDER,), daemon=True, name="soak-trace").start()
