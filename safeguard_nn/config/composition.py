"""One way to compose the run config: Hydra over the packaged ``conf/``, then typed objects.

- :data:`CONF_DIR`: the YAML configs that ship inside the package (``safeguard_nn/conf``; the
  repository's top-level ``conf`` is a link to it), so an installed package finds them from any
  working directory.
- :func:`compose`: ``conf/<name>.yaml`` with Hydra overrides, exactly as ``train.py`` /
  ``evaluate.py`` compose it (the structured schemas registered first, so a misspelt key or a
  wrongly typed value fails here with Hydra's message).
- :func:`to_typed`: the composed ``DictConfig`` as the schema's dataclasses
  (:class:`~safeguard_nn.config.schema.TrainConfig` /
  :class:`~safeguard_nn.config.schema.EvaluateConfig`) via ``OmegaConf.to_object``. The entry
  points call it once (:func:`safeguard_nn.cli.run.typed_config`); nothing below them reads a
  ``DictConfig``. Every kind checks its own values when it is built
  (:mod:`safeguard_nn.config.checks`), so the conversion is the one check.
- :func:`to_yaml`: a typed config as the YAML that checkpoints store.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import TypeVar, overload

from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from omegaconf import DictConfig, OmegaConf

from safeguard_nn.config.paths import CONF_DIR, resolve_conf_path
from safeguard_nn.config.schema import RunConfig, register_configs
from safeguard_nn.errors import ConfigError

__all__ = ["CONF_DIR", "compose", "load_config", "resolve_conf_path", "to_typed", "to_yaml"]

C = TypeVar("C", bound=RunConfig)


def compose(
    name: str = "train",
    overrides: Sequence[str] = (),
    config_dir: str | Path = CONF_DIR,
    return_hydra_config: bool = False,
) -> DictConfig:
    """Compose ``<config_dir>/<name>.yaml`` with Hydra ``overrides`` (as the entry points do)."""
    register_configs()
    with initialize_config_dir(config_dir=str(Path(config_dir).resolve()), version_base="1.3"):
        return hydra_compose(
            config_name=name, overrides=list(overrides), return_hydra_config=return_hydra_config
        )


@overload
def to_typed(cfg: DictConfig, kind: type[C]) -> C: ...
@overload
def to_typed(cfg: DictConfig, kind: None = None) -> RunConfig: ...
def to_typed(cfg: DictConfig, kind: type[C] | None = None) -> RunConfig:
    """The composed config (without its ``hydra`` node) as the schema's dataclasses.

    ``kind`` checks the result's class (e.g. :class:`TrainConfig`). A key the composed config
    holds but its kind's class has not (only ``+key=...`` can add one) is a ConfigError, not
    dropped.
    """
    _no_stray_keys(cfg, "")
    typed = OmegaConf.to_object(cfg)
    if not isinstance(typed, RunConfig):
        raise TypeError(f"the composed config is not a run config: {type(typed).__name__}")
    if kind is not None and not isinstance(typed, kind):
        raise TypeError(f"expected a {kind.__name__}, got a {type(typed).__name__}")
    return typed


def _no_stray_keys(node: DictConfig, prefix: str) -> None:
    """Every key of a structured node is a field of its class (recursively)."""
    cls = OmegaConf.get_type(node)
    names = {f.name for f in fields(cls)} if cls is not None and is_dataclass(cls) else None
    for key in node:
        name = str(key)
        if name == "hydra":
            continue
        path = f"{prefix}.{name}" if prefix else name
        if names is not None and name not in names:
            kind = getattr(cls, "__name__", "the schema")
            raise ConfigError(
                f"{path} is not a key of {kind} (the composed {prefix or 'config'}): "
                "each kind has its own keys, docs/configuration.md"
            )
        child = node._get_node(key)
        if isinstance(child, DictConfig) and not child._is_missing() and not child._is_none():
            _no_stray_keys(child, path)


def load_config(name: str = "train", overrides: Sequence[str] = ()) -> RunConfig:
    """:func:`compose` then :func:`to_typed`: the typed config of ``name`` with ``overrides``."""
    return to_typed(compose(name, overrides))


def to_yaml(cfg: RunConfig) -> str:
    """A typed config as YAML (what checkpoints store under ``config``)."""
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))
