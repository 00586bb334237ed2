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
  ``DictConfig``. Value ranges are checked by :func:`safeguard_nn.config.validate.validate_config`,
  the one place for them, which the library's :func:`train` / :func:`evaluate` call first.
- :func:`to_yaml`: a typed config as the YAML that checkpoints store.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TypeVar, overload

from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from omegaconf import DictConfig, OmegaConf

from safeguard_nn.config.schema import RunConfig, register_configs

__all__ = ["CONF_DIR", "compose", "load_config", "resolve_conf_path", "to_typed", "to_yaml"]

#: The packaged Hydra configs (``conf/`` of the repository is a link to this folder).
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"

C = TypeVar("C", bound=RunConfig)


def resolve_conf_path(path: str | Path) -> Path:
    """A file the configs name (e.g. ``scenario.path=conf/encounters/bend.yaml``), from any
    working directory.

    A path that exists as given wins; otherwise a relative ``conf/<rest>`` is the packaged
    :data:`CONF_DIR`/``<rest>`` if that file exists; anything else is returned as given, so a
    missing file is reported under the name the user wrote.
    """
    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    if len(p.parts) >= 2 and p.parts[0] == "conf" and CONF_DIR.joinpath(*p.parts[1:]).is_file():
        return CONF_DIR.joinpath(*p.parts[1:])
    return p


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

    ``kind`` checks the result's class (e.g. :class:`TrainConfig`).
    """
    typed = OmegaConf.to_object(cfg)
    if not isinstance(typed, RunConfig):
        raise TypeError(f"the composed config is not a run config: {type(typed).__name__}")
    if kind is not None and not isinstance(typed, kind):
        raise TypeError(f"expected a {kind.__name__}, got a {type(typed).__name__}")
    return typed


def load_config(name: str = "train", overrides: Sequence[str] = ()) -> RunConfig:
    """:func:`compose` then :func:`to_typed`: the typed config of ``name`` with ``overrides``."""
    return to_typed(compose(name, overrides))


def to_yaml(cfg: RunConfig) -> str:
    """A typed config as YAML (what checkpoints store under ``config``)."""
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))
