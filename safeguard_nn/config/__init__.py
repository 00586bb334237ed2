"""The run config as typed data: its schema (one dataclass per kind of scenario, saturation,
safeguard, vehicle, actuators and loss, each checking its own values when it is built), one
:func:`compose` and the typed conversion at the edge (:func:`to_typed`). Nothing here builds
an object of the package: that is :mod:`safeguard_nn.assembly`."""

from safeguard_nn.config.composition import CONF_DIR, compose, load_config, to_typed, to_yaml
from safeguard_nn.config.schema import EvaluateConfig, RunConfig, TrainConfig, register_configs

__all__ = [
    "CONF_DIR",
    "EvaluateConfig",
    "RunConfig",
    "TrainConfig",
    "compose",
    "load_config",
    "register_configs",
    "to_typed",
    "to_yaml",
]
