"""deploy/ray/cluster.yaml is a config Ray's cluster launcher accepts (its own schema check)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

CONFIG = Path(__file__).resolve().parents[2] / "deploy" / "ray" / "cluster.yaml"


def load() -> dict[str, Any]:
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'pushwatch[cluster]')")
    import yaml  # a dependency of Ray's

    config: dict[str, Any] = yaml.safe_load(CONFIG.read_text())
    return config


def launcher_checked(config: dict[str, Any]) -> None:
    from ray.autoscaler._private.util import prepare_config, validate_config

    validate_config(prepare_config(config))


def test_the_shipped_cluster_config_passes_rays_schema() -> None:
    config = load()
    launcher_checked(config)
    assert config["provider"]["type"] == "local"
    assert any("[cluster]" in command for command in config["setup_commands"])


def test_a_misspelt_field_is_refused_so_the_check_can_fail() -> None:
    config = load()
    config["setup_comands"] = config.pop("setup_commands")
    with pytest.raises(Exception, match="setup_comands"):
        launcher_checked(config)
