"""Node parameters of the perception stages from the CLI's ``--backend`` and ``--perception-config``, and the
PerceptionConfig a perception node builds from its parameters."""

from __future__ import annotations

from typing import Any

from reisom_nodes.stages import STAGES


def stage_parameters(backend: str, perception_config: str | None,
                     overrides: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """Node parameters for every stage kind; validates the choice before any node starts."""
    params = {"config_file": perception_config or "", "backend": backend or "", "overrides": list(overrides or [])}
    perception_config_of(params["config_file"], params["backend"], params["overrides"])
    return {kind: dict(params) for kind in STAGES}


def perception_config_of(config_file: str, backend: str, overrides: list[str]):
    """PerceptionConfig from a YAML file (or defaults), dotted overrides, then the CLI backend choice."""
    from reisom_core.configio import load_yaml
    from reisom_core.perception import PerceptionConfig, select_backends

    config = load_yaml(PerceptionConfig, config_file or None, list(overrides))
    return select_backends(config, backend or None)
