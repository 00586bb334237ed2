"""Batched planar geometry from the paper's notation section.

Every function accepts tensors with any number of leading batch dimensions; vectors in the plane
have a trailing dimension of size 2. Planar vectors are NED (north, east) in metres; angles are
course/heading angles in radians measured from North towards East, so that ``angle(unit(x)) == x``
and the rotation ``S`` turns North into East (a starboard, i.e. clockwise-on-the-chart, quarter
turn).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

__all__ = [
    "R",
    "S",
    "angle",
    "dot",
    "rotate",
    "rotate_T",
    "safe_norm",
    "safe_sqrt",
    "sgn",
    "ssa",
    "unit",
    "where_chain",
]


def S(z: Tensor) -> Tensor:
    """Apply ``S = [[0, -1], [1, 0]]`` to ``z`` of shape (..., 2): ``S z = (-z2, z1)``."""
    return torch.stack((-z[..., 1], z[..., 0]), dim=-1)


def R(z: Tensor) -> Tensor:
    """Rotation matrix ``R(z) = (z  Sz)`` of shape (..., 2, 2) for a unit vector ``z`` (..., 2)."""
    return torch.stack((z, S(z)), dim=-1)


def rotate(z: Tensor, x: Tensor) -> Tensor:
    """``R(z) x`` without forming the matrix: ``x1 z + x2 S z`` (complex product ``z * x``)."""
    z1, z2 = z[..., 0], z[..., 1]
    x1, x2 = x[..., 0], x[..., 1]
    return torch.stack((z1 * x1 - z2 * x2, z2 * x1 + z1 * x2), dim=-1)


def rotate_T(z: Tensor, x: Tensor) -> Tensor:
    """``R(z)ᵀ x = (zᵀx, (Sz)ᵀx)``: ``x`` expressed in the frame whose first axis is ``z``."""
    z1, z2 = z[..., 0], z[..., 1]
    x1, x2 = x[..., 0], x[..., 1]
    return torch.stack((z1 * x1 + z2 * x2, -z2 * x1 + z1 * x2), dim=-1)


def dot(a: Tensor, b: Tensor) -> Tensor:
    """Inner product over the last dimension."""
    return (a * b).sum(dim=-1)


def sgn(x: Tensor) -> Tensor:
    """Signum with ``sgn(0) = 1`` (paper notation); values in {-1, 1}, zero gradient."""
    one = torch.ones((), dtype=x.dtype, device=x.device)
    return torch.where(x >= 0, one, -one)


def ssa(angle_rad: Tensor) -> Tensor:
    """Smallest signed angle: map any angle (rad) to the interval [-π, π)."""
    y = torch.remainder(angle_rad + math.pi, 2.0 * math.pi) - math.pi
    return torch.where(y >= math.pi, y - 2.0 * math.pi, y)  # remainder may round up to 2π


def unit(angle_rad: Tensor) -> Tensor:
    """Unit vector ``(cos χ, sin χ)`` (NED) of a course angle χ in rad; shape (..., 2)."""
    return torch.stack((torch.cos(angle_rad), torch.sin(angle_rad)), dim=-1)


def angle(z: Tensor) -> Tensor:
    """Course angle ``atan2(z2, z1)`` in rad, in (-π, π], of a vector ``z`` (..., 2)."""
    return torch.atan2(z[..., 1], z[..., 0])


def safe_sqrt(x: Tensor, eps: float | None = None) -> Tensor:
    """``sqrt(max(x, 0))`` with a finite derivative everywhere.

    For ``x < eps`` the square root is replaced by the chord ``x / sqrt(eps)`` (exact at 0 and at
    ``eps``), so the derivative is bounded by ``1 / sqrt(eps)`` instead of being infinite at 0.
    ``eps`` defaults to the machine epsilon of ``x``'s dtype, which keeps the value error below
    ``sqrt(eps) / 4``. Both ``torch.where`` branches receive sanitised inputs so that no NaN or inf
    gradient leaks from the branch that was not selected.
    """
    if eps is None:
        eps = torch.finfo(x.dtype).eps
    x = torch.clamp(x, min=0.0)
    big = x > eps
    root = torch.sqrt(torch.where(big, x, torch.ones_like(x)))
    return torch.where(big, root, x / math.sqrt(eps))


def safe_norm(x: Tensor) -> Tensor:
    """Euclidean norm over the last dimension, exact, with a zero (not NaN) gradient at ``x = 0``.

    Away from 0 the gradient ``x/|x|`` is bounded, so only the single point 0 needs a guard.
    """
    n2 = dot(x, x)
    pos = n2 > 0
    return torch.where(pos, torch.sqrt(torch.where(pos, n2, torch.ones_like(n2))), n2)


def where_chain(n: int, limit: int) -> bool:
    """Whether a selection among ``n`` table entries is written as a chain of ``torch.where``.

    True for 2 ≤ ``n`` ≤ ``limit`` outside TorchScript tracing and ``torch.export``: the chain
    unrolls over ``n``, which would fix an exported graph's table size (an export keeps it a
    free dimension), so exports keep the ``searchsorted`` / ``argmax`` + ``gather`` form.
    """
    exporting = getattr(torch.compiler, "is_exporting", None)  # torch ≥ 2.5
    if torch.jit.is_tracing() or (exporting is not None and exporting()):
        return False
    return 2 <= n <= limit
