"""The tensors a closed loop holds, found and swapped for tracing.

Used by :mod:`safeguard_nn.sim._fused.aoti`.

Every tensor the module holds — parameters, buffers and plain tensor attributes such as a
path's tables, the obstacles and the current — becomes an explicit input of the compiled
functions, so in-place or replaced data is always seen; :class:`TensorSlots` finds them and
puts tracing values into them.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from torch import Tensor, nn

__all__ = ["TensorSlots"]


@dataclass(frozen=True)
class _Slot:
    owner: Any
    attr: str
    name: str
    is_param: bool


class TensorSlots:
    """Every tensor reachable from a module: parameters, buffers and plain tensor attributes.

    Plain attributes are searched in the module tree and, recursively (4 levels), in the
    non-module objects it holds (e.g. a :class:`~safeguard_nn.geometry.paths.Path`). Tensors held in
    lists, tuples or dicts cannot be swapped and raise ``TypeError`` (they would be silently
    baked into the graph). Python numbers, strings and booleans found on the way are baked into
    the traced graph; :meth:`signature` includes their values, so changing one re-traces.
    Not seen: objects with ``__slots__`` and anything deeper than 4 levels.
    """

    def __init__(self, module: nn.Module) -> None:
        self.slots: list[_Slot] = []
        self.scalars: list[tuple[Any, str, str]] = []  # (owner, attribute, name)
        seen: set[int] = set()
        for mname, mod in module.named_modules():
            prefix = f"{mname}." if mname else ""
            for k, p in mod._parameters.items():
                if p is not None:
                    self.slots.append(_Slot(mod, k, prefix + k, True))
            for k, b in mod._buffers.items():
                if b is not None:
                    self.slots.append(_Slot(mod, k, prefix + k, False))
            self._walk(mod, prefix, seen, depth=0, module_level=True)

    def _walk(self, obj: Any, prefix: str, seen: set[int], depth: int, module_level: bool) -> None:
        if id(obj) in seen or depth > 4:
            return
        seen.add(id(obj))
        for k, v in vars(obj).items():
            if module_level and k in ("_parameters", "_buffers", "_modules"):
                continue
            if isinstance(v, Tensor):
                self.slots.append(_Slot(obj, k, prefix + k, False))
            elif isinstance(v, (bool, int, float, str)):
                if not k.startswith("_"):  # not hooks and other private bookkeeping
                    self.scalars.append((obj, k, prefix + k))
            elif isinstance(v, (list, tuple, dict)):
                values = v.values() if isinstance(v, dict) else v
                if any(isinstance(e, Tensor) for e in values):
                    raise TypeError(f"{prefix}{k}: tensors in a container cannot be traced")
                if not k.startswith("_") and all(
                    isinstance(e, (bool, int, float, str)) for e in values
                ):
                    self.scalars.append((obj, k, prefix + k))
            elif not isinstance(v, (nn.Module, type)) and hasattr(v, "__dict__"):
                self._walk(v, f"{prefix}{k}.", seen, depth + 1, module_level=False)

    def tensors(self) -> list[Tensor]:
        """The current tensors, in slot order."""
        return [self._get(s) for s in self.slots]

    def signature(self) -> tuple[Any, ...]:
        """Names, shapes, strides, dtypes, devices and requires_grad of the tensors and the
        values of the Python scalars: a change needs a new trace."""
        tensors = tuple(
            (s.name, tuple(t.shape), t.stride(), t.dtype, t.device, t.requires_grad)
            for s, t in zip(self.slots, self.tensors(), strict=True)
        )
        scalars = tuple((name, repr(getattr(o, k, None))) for o, k, name in self.scalars)
        return tensors + scalars

    def grad_indices(self) -> list[int]:
        """Slots holding parameters that require grad."""
        return [i for i, s in enumerate(self.slots) if s.is_param and self._get(s).requires_grad]

    @staticmethod
    def _get(s: _Slot) -> Tensor:
        if s.is_param:
            return s.owner._parameters[s.attr]
        if isinstance(s.owner, nn.Module) and s.attr in s.owner._buffers:
            buf = s.owner._buffers[s.attr]
            assert buf is not None
            return buf
        value: Tensor = getattr(s.owner, s.attr)
        return value

    @staticmethod
    def _set(s: _Slot, value: Tensor) -> None:
        if s.is_param:
            s.owner._parameters[s.attr] = value
        elif isinstance(s.owner, nn.Module) and s.attr in s.owner._buffers:
            s.owner._buffers[s.attr] = value
        else:
            object.__setattr__(s.owner, s.attr, value)

    @contextmanager
    def swapped(self, values: Sequence[Tensor]) -> Iterator[None]:
        """Temporarily put ``values`` into the slots (for tracing)."""
        old = self.tensors()
        try:
            for s, v in zip(self.slots, values, strict=True):
                self._set(s, v)
            yield
        finally:
            for s, v in zip(self.slots, old, strict=True):
                self._set(s, v)
