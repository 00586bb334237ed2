"""The range checks every config kind applies to its own fields when it is built.

Each schema dataclass (:mod:`safeguard_nn.config.schema` and its kinds) calls these from its
``__post_init__``, so a config is checked once, when
:func:`~safeguard_nn.config.composition.to_typed` turns the composed YAML into the dataclasses
(or when a variant is made with :func:`dataclasses.replace`). Every problem raises
:class:`~safeguard_nn.errors.ConfigError` with a message naming the key and the value, e.g.
``guidance.lookahead_m must be > 0, got -1.0`` (docs/reliability.md lists every rule).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

from safeguard_nn.errors import ConfigError

__all__ = [
    "choice",
    "finite_leaves",
    "integer",
    "kind_of",
    "non_negative",
    "number",
    "positive",
    "solver_methods",
]


def number(value: Any, key: str) -> float:
    """``value`` as a finite float (ConfigError naming ``key`` otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{key} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(f"{key} must be finite, got {value}")
    return x


def positive(value: Any, key: str) -> float:
    """A finite number > 0."""
    x = number(value, key)
    if x <= 0:
        raise ConfigError(f"{key} must be > 0, got {value}")
    return x


def non_negative(value: Any, key: str) -> float:
    """A finite number ≥ 0."""
    x = number(value, key)
    if x < 0:
        raise ConfigError(f"{key} must be >= 0, got {value}")
    return x


def integer(value: Any, key: str, lo: int) -> int:
    """An integer ≥ ``lo``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{key} must be an integer, got {value!r}")
    if value < lo:
        raise ConfigError(f"{key} must be >= {lo}, got {value}")
    return int(value)


def choice(value: Any, key: str, allowed: tuple[str, ...]) -> str:
    """One of ``allowed``."""
    if value not in allowed:
        raise ConfigError(f"{key} must be one of {', '.join(allowed)}; got {value!r}")
    return str(value)


def kind_of(value: Any, key: str, kind: str, kinds: tuple[str, ...], group: str) -> None:
    """The tag field ``key`` of a config kind (``scenario.name``, ``saturation.kind``,
    ``vehicle.name``, ``loss.kind``) names the kind it was composed as.

    The kind is chosen with the group (``scenario=file``), which selects its class; the tag is
    the kind's name, so setting it to another kind's name would describe a config the class
    cannot hold.
    """
    choice(value, key, kinds)
    if value != kind:
        raise ConfigError(
            f"{key}={value} does not fit the composed {group}={kind}: choose the kind with "
            f"{group}={value} (each kind has its own fields, docs/configuration.md)"
        )


def finite_leaves(node: Any, prefix: str) -> None:
    """No NaN or ±inf in any number of a plain container tree (list items as ``key[i]``)."""
    for key, value in _leaves(node, prefix):
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{key} must be finite, got {value}")


def _leaves(node: Any, prefix: str) -> Iterator[tuple[str, Any]]:
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _leaves(value, f"{prefix}[{i}]")
    else:
        yield prefix, node


def solver_methods() -> tuple[str, ...]:
    """The torchdiffeq method names ``sim.method`` may take (``scipy_solver`` excluded)."""
    from torchdiffeq._impl.odeint import SOLVERS

    return tuple(sorted(m for m in SOLVERS if m != "scipy_solver"))
