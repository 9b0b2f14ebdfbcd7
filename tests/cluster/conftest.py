"""The cluster tests' one Ray cluster, started once per module and always stopped."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.cluster.ray_cluster import HEAD, NODE, RayCluster
from tests.deploy.netns import Lab, NetnsUnavailable, check_available
from tests.deploy.procs import Processes


@pytest.fixture(scope="module")
def ray_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RayCluster]:
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'pushwatch[cluster]')")
    try:
        check_available()
    except NetnsUnavailable as err:
        pytest.skip(f"network namespaces unavailable: {err}")
    cluster = RayCluster(Lab(hosts=(HEAD, NODE)), Processes(tmp_path_factory.mktemp("ray-logs")))
    try:
        cluster.lab.build()
        cluster.start()
        yield cluster
    finally:
        cluster.stop()
        assert cluster.lab.leftovers() == [], "namespaces left behind"
