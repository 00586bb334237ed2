"""ONNX export of :class:`~safeguard_nn.export.function.GuidanceFunction` (torch.onnx, dynamo).

torch's ONNX exporter needs three replacements here, given as a ``custom_translation_table``:

- ``aten.searchsorted`` (used by :meth:`safeguard_nn.geometry.paths.Path.evaluate` to find the path
  piece
  of θ) has no ONNX translation; it becomes an exact count of the piece starts ≤ θ.
- ``aten.softplus`` and ``aten.sigmoid`` map to the ONNX ops of the same names, whose float64
  kernels in onnxruntime are not accurate to double precision (measured with onnxruntime 1.32:
  Softplus off by up to 2e-9, Sigmoid by up to 1e-3 relative at x = −30, which moved σ_φ by
  2e-10). They become log(1 + eˣ) and 1 / (1 + e⁻ˣ) from ``Exp``/``Log``, the formulas torch
  uses, accurate to ~1e-16 absolute.

onnx and onnxscript are optional dependencies (``pip install 'safeguard-nn[export]'``).
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Callable
from typing import Any

import torch
from torch import Tensor

from safeguard_nn.errors import OnnxUnavailableError
from safeguard_nn.export.function import MOVING_INPUT, OUTPUT_NAMES, GuidanceFunction, input_names

__all__ = ["ONNX_OPSET", "OnnxUnavailableError", "onnx_bytes"]

#: ONNX opset of the exported graph
ONNX_OPSET = 18
_FLOAT, _INT32, _INT64, _DOUBLE = 1, 6, 7, 11  # onnx.TensorProto data types


def _opset() -> Any:
    """onnxscript's opset 18 builder (typed ``Any``: its per-op type variables are too strict)."""
    from onnxscript import opset18

    return opset18


def _const_like(value: float, like: Any) -> Any:
    import onnx

    op = _opset()

    tensor = onnx.helper.make_tensor("c", _DOUBLE, [], [float(value)])
    return op.CastLike(op.Constant(value=tensor), like)


def _searchsorted(
    sorted_sequence: Any,
    self: Any,
    out_int32: bool = False,
    right: bool = False,
    side: str | None = None,
    sorter: Any = None,
) -> Any:
    """``aten.searchsorted.Tensor`` as a count: the number of entries < value (≤ if right).

    Exact for an ascending ``sorted_sequence`` (…, P) and values (…, M); O(P) per value.
    """
    op = _opset()

    if sorter is not None:
        raise NotImplementedError("searchsorted with a sorter is not exported")
    cmp = op.LessOrEqual if (right or side == "right") else op.Less
    hits = cmp(op.Unsqueeze(sorted_sequence, [-2]), op.Unsqueeze(self, [-1]))
    return op.ReduceSum(op.Cast(hits, to=_INT32 if out_int32 else _INT64), [-1], keepdims=0)


def _scalar_tensor(
    s: Any, dtype: int = -1, layout: str = "", device: str = "", pin_memory: bool = False
) -> Any:
    """``aten.scalar_tensor``: a Python number becomes a constant *of the target dtype*.

    onnxscript's own translation makes a float32 constant and casts it, which rounds every
    Python float in a float64 graph (π by 9e-8, log 2 by 2e-9).
    """
    import onnx

    op = _opset()

    dtype = _FLOAT if dtype == -1 else dtype
    if isinstance(s, (bool, int, float)):
        return op.Constant(value=onnx.helper.make_tensor("c", dtype, [], [s]))
    return op.Cast(s, to=dtype)


def _sinc(self: Any) -> Any:
    """``aten.sinc``: 1 at 0, else sin(πx)/(πx) with π in the input's dtype (as torch)."""
    op = _opset()

    pi_x = op.Mul(self, _const_like(math.pi, self))
    zero = op.Equal(self, _const_like(0.0, self))
    return op.Where(zero, _const_like(1.0, self), op.Div(op.Sin(pi_x), pi_x))


def _softplus(self: Any, beta: float = 1.0, threshold: float = 20.0) -> Any:
    """``aten.softplus``: x where βx > threshold, else log(1 + e^{βx})/β (as torch)."""
    op = _opset()

    bx = op.Mul(self, _const_like(beta, self))
    soft = op.Div(op.Log(op.Add(_const_like(1.0, self), op.Exp(bx))), _const_like(beta, self))
    return op.Where(op.Greater(bx, _const_like(threshold, self)), self, soft)


def _sigmoid(self: Any) -> Any:
    """``aten.sigmoid``: 1 / (1 + e^{−x})."""
    op = _opset()

    one = _const_like(1.0, self)
    return op.Div(one, op.Add(one, op.Exp(op.Neg(self))))


def onnx_bytes(
    model: GuidanceFunction, args: tuple[Tensor, ...], metadata: dict[str, str] | None = None
) -> bytes:
    """Serialised ONNX model of ``model`` traced at ``args``; B, P and K are dynamic axes.

    The nodes' debugging metadata (stack traces with local file paths) is dropped; ``metadata``
    is stored as the model's ``metadata_props``.

    Raises:
        OnnxUnavailableError: if onnx or onnxscript is missing.
    """
    try:
        import onnx  # noqa: F401
        import onnxscript  # noqa: F401
    except ImportError as err:
        raise OnnxUnavailableError(
            f"format=onnx needs the packages onnx and onnxscript ({err}); "
            "install them with: pip install 'safeguard-nn[export]'"
        ) from err
    from torch.export import Dim

    batch, pieces, obstacles = Dim("batch"), Dim("pieces"), Dim("obstacles")
    names = input_names(model.moving)
    shapes: dict[str, Any] = {n: {0: batch} for n in names}
    shapes["path"] = {0: batch, 1: pieces}
    shapes["obstacles"] = {0: batch, 1: obstacles}
    if model.moving:
        shapes[MOVING_INPUT] = {0: batch, 1: obstacles}
    aten = torch.ops.aten
    table: dict[Callable[..., Any], Callable[..., Any]] = {
        aten.searchsorted.Tensor: _searchsorted,
        aten.softplus.default: _softplus,
        aten.sigmoid.default: _sigmoid,
        aten.scalar_tensor.default: _scalar_tensor,
        aten.sinc.default: _sinc,
    }
    default_dtype = torch.get_default_dtype()
    registry_log = logging.getLogger("torch.onnx._internal.exporter._registration")
    level = registry_log.level
    registry_log.setLevel(logging.ERROR)  # "torchvision is not installed. Skipping ..."
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # Python float constants (π in atan2, log 2 in log_cosh, …) become scalar tensors of the
        # *default* dtype in the exported graph; float32 would round them (π by 9e-8).
        torch.set_default_dtype(torch.float64)
        try:
            program = torch.onnx.export(
                model,
                args,
                dynamo=True,
                opset_version=ONNX_OPSET,
                input_names=list(names),
                output_names=list(OUTPUT_NAMES),
                dynamic_shapes=shapes,
                custom_translation_table=table,
                external_data=False,
                verbose=False,
            )
        finally:
            torch.set_default_dtype(default_dtype)
            registry_log.setLevel(level)
    if program is None:  # pragma: no cover - dynamo=True always returns a program
        raise RuntimeError("torch.onnx.export returned no program")
    proto = program.model_proto
    for node in proto.graph.node:
        del node.metadata_props[:]
    for key, value in (metadata or {}).items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    return bytes(proto.SerializeToString())
