"""A real two-node Ray cluster on this machine, each node in a network namespace of its own.

`ray start` never binds a node to loopback: it swaps 127.0.0.1 for the machine's own interface
address (ray._private.services.resolve_ip_for_localhost), which no test may reach. So each node
lives in a namespace of the deploy tests' lab (tests/deploy/netns.py) with its own link-local
address as --node-ip-address, and the driver runs inside the head's namespace too, reaching
nothing but namespace addresses. Token authentication stays on (Ray 2.61's default): the
cluster gets a fresh token of its own, passed to every node and driver by RAY_AUTH_TOKEN_PATH.

Stopping never uses `ray stop`, which ends every Ray process of the machine, other people's
included: the nodes' process groups are killed, then everything still inside the namespaces
(Lab.destroy), then the namespaces.
"""

from __future__ import annotations

import os
import secrets
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tests.deploy.netns import Lab
from tests.deploy.procs import REPO, Proc, Processes

RAY = str(Path(sys.executable).with_name("ray"))
HEAD, NODE = "head", "node"
GCS_PORT = 6380  # every namespace has its own ports
START_TIMEOUT_S = 120.0  # a loaded 2-core machine takes 10-25 s per node
STARTED = "Ray runtime started"
OBJECT_STORE_BYTES = 100 * 1024 * 1024  # small: a run's recording is a few MB


@dataclass
class RayCluster:
    lab: Lab
    procs: Processes
    # Short on purpose: Ray's Unix sockets live below it and sun_path has 108 bytes.
    root: Path = field(default_factory=lambda: Path(tempfile.mkdtemp(prefix="pwray", dir="/tmp")))
    cpus_per_node: int = 1
    # Each node in a session of its own (the default, as `ray start` on a machine of its own):
    # on a loaded Linux machine with autogroups, each session gets an equal share of the CPUs.
    # The benchmark starts the nodes in its own session instead, so that they get what a
    # local pool started from it gets.
    own_sessions: bool = True

    @property
    def address(self) -> str:
        return f"{self.lab.ip_of(HEAD)}:{GCS_PORT}"

    @property
    def token_path(self) -> Path:
        return self.root / "token"

    def node_tmp(self, host: str) -> Path:
        """TMPDIR of the node's workers: where a run's working directory shows its node."""
        return self.root / f"{host}-tmp"

    def env(self) -> list[str]:
        """``env NAME=VALUE ...``: what every Ray process of this cluster and its driver get."""
        values = {
            "RAY_AUTH_TOKEN_PATH": str(self.token_path),
            "RAY_USAGE_STATS_ENABLED": "0",
            "PYTHONPATH": os.environ.get("PYTHONPATH", ""),  # the tree under test, on workers too
        }
        return ["env", *(f"{k}={v}" for k, v in values.items())]

    def prefix(self, host: str = HEAD, **extra: str) -> list[str]:
        """Run a command on ``host`` (in its namespace) with this cluster's environment."""
        return [*self.lab.exec_prefix(host), *self.env(), *(f"{k}={v}" for k, v in extra.items())]

    def start(self) -> None:
        self.token_path.write_text(secrets.token_hex(32))
        self.token_path.chmod(0o600)
        common = [
            f"--num-cpus={self.cpus_per_node}", "--num-gpus=0", "--disable-usage-stats",
            f"--object-store-memory={OBJECT_STORE_BYTES}", "--block",
        ]  # fmt: skip
        head_args = [
            "--head", f"--port={GCS_PORT}", "--include-dashboard=false",
            f"--node-ip-address={self.lab.ip_of(HEAD)}", f"--temp-dir={self.root / HEAD}",
        ]  # fmt: skip
        self._start_node(HEAD, head_args + common)
        node_args = [
            f"--address={self.address}", f"--node-ip-address={self.lab.ip_of(NODE)}",
            f"--temp-dir={self.root / NODE}",
        ]  # fmt: skip
        self._start_node(NODE, node_args + common)

    def _start_node(self, host: str, args: Sequence[str]) -> Proc:
        tmp = self.node_tmp(host)
        tmp.mkdir()
        argv = [*self.prefix(host, TMPDIR=str(tmp)), RAY, "start", *args]
        if self.own_sessions:
            proc = self.procs.start(f"ray-{host}", argv)
        else:  # stop() kills it with everything else in its namespace, by pid
            self.procs.logs.mkdir(parents=True, exist_ok=True)
            log = self.procs.logs / f"ray-{host}.log"
            with log.open("wb") as out:
                popen = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=out,
                                         stderr=subprocess.STDOUT, cwd=REPO)  # fmt: skip
            proc = Proc(f"ray-{host}", popen, log)
            self.procs.procs.append(proc)
        self.procs.wait_for_output(proc, STARTED, timeout_s=START_TIMEOUT_S)
        return proc

    def run(
        self, argv: Sequence[str], timeout_s: float = 300.0, host: str = HEAD
    ) -> subprocess.CompletedProcess[str]:
        """A driver command in ``host``'s namespace, as a user on that node would type it."""
        return subprocess.run(
            [*self.prefix(host), *argv],
            capture_output=True, text=True, timeout=timeout_s, stdin=subprocess.DEVNULL, cwd=REPO,
        )  # fmt: skip

    def stop(self) -> None:
        """Everything in the namespaces killed by pid (the nodes and their workers), the
        namespaces deleted, the node processes reaped, the files removed."""
        self.lab.destroy()
        self.procs.stop_all()
        shutil.rmtree(self.root, ignore_errors=True)
