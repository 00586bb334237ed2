"""Variants of a typed config by dotted key: :func:`dataclasses.replace` down a path.

The studies vary one setting of a composed, typed config (e.g. the guidance margin) without
editing a copy of a ``DictConfig``::

    replace_path(cfg, "guidance.safety_margin_m", 1.0)
    # == replace(cfg, guidance=replace(cfg.guidance, safety_margin_m=1.0))

The original is left unchanged; nested dataclasses on the path are rebuilt, the others shared.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

from safeguard_nn.errors import ConfigError

__all__ = ["replace_path", "replace_paths"]

D = TypeVar("D")


def replace_path(cfg: D, path: str, value: Any) -> D:
    """A copy of the dataclass ``cfg`` with the field at the dotted ``path`` set to ``value``.

    Raises:
        ConfigError: a part of ``path`` names no field of the dataclass it is looked up in.
    """
    return _replace(cfg, path.split("."), value, path)


def _replace(cfg: D, parts: list[str], value: Any, path: str) -> D:
    head, rest = parts[0], parts[1:]
    if not dataclasses.is_dataclass(cfg) or isinstance(cfg, type):
        raise ConfigError(f"cannot set {path!r}: {type(cfg).__name__} is not a config dataclass")
    if head not in {f.name for f in dataclasses.fields(cfg)}:
        raise ConfigError(f"cannot set {path!r}: {type(cfg).__name__} has no field {head!r}")
    new = _replace(getattr(cfg, head), rest, value, path) if rest else value
    return dataclasses.replace(cfg, **{head: new})


def replace_paths(cfg: D, values: Mapping[str, Any]) -> D:
    """:func:`replace_path` for every ``dotted.key → value`` of ``values``, in order."""
    for path, value in values.items():
        cfg = replace_path(cfg, path, value)
    return cfg
