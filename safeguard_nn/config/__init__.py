"""The run config: its schema (dataclasses), one :func:`compose`, the typed conversion at the
edge (:func:`to_typed`), the range checks (:func:`validate_config`) and the builders that
make the package's objects from it (:mod:`safeguard_nn.config.build`)."""

from safeguard_nn.config.build import build_setup
from safeguard_nn.config.composition import CONF_DIR, compose, load_config, to_typed, to_yaml
from safeguard_nn.config.schema import EvaluateConfig, RunConfig, TrainConfig, register_configs
from safeguard_nn.config.validate import validate_config

__all__ = [
    "CONF_DIR",
    "EvaluateConfig",
    "RunConfig",
    "TrainConfig",
    "build_setup",
    "compose",
    "load_config",
    "register_configs",
    "to_typed",
    "to_yaml",
    "validate_config",
]
