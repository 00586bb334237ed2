"""Saturation functions σ(B, y) for the safeguard, eqs. (20)–(22) of the paper.

Every saturation is an ``nn.Module`` called as ``sat(B, y)`` with the barrier value ``B`` [m] of
shape (...) and the extra input ``y`` of shape (..., 4) = (z_o in the vehicle's body frame (2
components), ν₁ [m/s], ν₂ [m/s]); it returns σ of shape (...) in (−1, 1) with Bσ(B) > 0 for B ≠ 0,
which is all Theorem 2 needs. :class:`TanhSaturation` ignores ``y``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

__all__ = [
    "A_LO_CAP",
    "LogCosh",
    "NeuralSaturation",
    "Saturation",
    "Swish",
    "TanhSaturation",
    "log_cosh",
]


def log_cosh(x: Tensor) -> Tensor:
    """log(cosh x) without overflow: |x| + softplus(−2|x|) − log 2."""
    ax = x.abs()
    return ax + torch.nn.functional.softplus(-2.0 * ax) - math.log(2.0)


class Swish(nn.Module):
    """swish(x) = x·ς(x) with ς the logistic function, eq. (24) (Ramachandran et al., 2017)."""

    def forward(self, x: Tensor) -> Tensor:
        return x * torch.sigmoid(x)


class LogCosh(nn.Module):
    """log(cosh(x)) activation, computed stably by :func:`log_cosh`."""

    def forward(self, x: Tensor) -> Tensor:
        return log_cosh(x)


#: Input specs of :class:`NeuralSaturation`: the paper's y = (z_o in the body frame (2), ν₁, ν₂),
#: and ``moving``: y plus the critical obstacle's velocity relative to the vehicle, w − ṗ,
#: in the frame (z_o, S z_o) (2 more; :func:`~safeguard_nn.guidance.law.safe_guidance`).
INPUTS = {"paper": 4, "moving": 6}


class Saturation(nn.Module):
    """Interface of a saturation function: ``forward(B, y) -> σ``."""

    #: number of components of the extra input y (:data:`INPUTS`)
    y_dim: int = 4

    def forward(self, B: Tensor, y: Tensor | None = None, offset: float = 0.0) -> Tensor:
        """σ = tanh(B / a(B, y) + offset); ``offset`` c ≥ 0 shifts σ(0) to tanh(c) (the Otter's
        safeguard, :func:`~safeguard_nn.guidance.kappa.boundary_offset`; 0: eqs. 20–21)."""
        raise NotImplementedError


class TanhSaturation(Saturation):
    """σ(B) = tanh(B / a), eq. (20), with slope parameter a > 0 [m].

    With ``a_min_time_s`` = T_a > 0 the slope parameter is max(a, T_a·U), U = |(ν₁, ν₂)| from y:
    the same speed-proportional floor as :class:`NeuralSaturation` (the Otter's safeguard,
    docs/otter_safety.md); T_a = 0 is eq. (20).
    """

    a: Tensor

    def __init__(self, a: float = 3.0, a_min_time_s: float = 0.0) -> None:
        super().__init__()
        if not math.isfinite(a) or a <= 0:
            raise ValueError(f"saturation.a must be positive and finite, got {a}")
        if not (math.isfinite(a_min_time_s) and a_min_time_s >= 0.0):
            raise ValueError(f"saturation.a_min_time_s must be >= 0, got {a_min_time_s}")
        self.register_buffer("a", torch.tensor(float(a), dtype=torch.float64))
        self.a_min_time_s = float(a_min_time_s)

    def forward(self, B: Tensor, y: Tensor | None = None, offset: float = 0.0) -> Tensor:
        a = self.a.to(B.dtype)
        if self.a_min_time_s:
            if y is None:
                raise ValueError("a speed floor (a_min_time_s > 0) needs the extra input y")
            a = torch.maximum(a, self.a_min_time_s * _speed(y).to(B.dtype))
        x = B / a
        return torch.tanh(x + offset if offset else x)

    def extra_repr(self) -> str:
        floor = f", a_min_time_s={self.a_min_time_s:g}" if self.a_min_time_s else ""
        return f"a={float(self.a):g}{floor}"


def _speed(y: Tensor) -> Tensor:
    """U = |(ν₁, ν₂)| from the extra input y = (z_o body (2), ν₁, ν₂), shape (...)."""
    return torch.linalg.vector_norm(y[..., 2:4], dim=-1)


_ACTIVATIONS: dict[str, type[nn.Module]] = {"swish": Swish, "logcosh": LogCosh}

#: Largest speed-proportional floor of a_φ, as a fraction of a_max (:class:`NeuralSaturation`).
A_LO_CAP = 0.9


class NeuralSaturation(Saturation):
    """σ_φ(x, y) = tanh(x / a_φ(x, y)) with a neural a_φ ∈ (a_lo, a_max), eq. (21), §4.3.

    The default network is the paper's: inputs (x = B, y) ∈ ℝ⁵, hidden layers of widths 30, 30 and
    10 with swish, swish and log(cosh) activations, and an output a_lo + (a_max − a_lo)·ς(·)
    (scaled logistic). The floor a_lo = min(T_a·U, 0.9·a_max) grows with the speed
    U = |(ν₁, ν₂)| (from y) at the rate ``a_min_time_s`` = T_a; the paper's network has T_a = 0,
    a_lo = 0. Because a_φ > 0, σ_φ(x, y)·x > tanh(x / a_max)·x > 0 for x ≠ 0 (eq. 22) for *any*
    weights; T_a > 0 also bounds the slope, 1/a_φ < 1/(T_a U), so the course command that σ_φ
    turns changes at most at ≈ U/a_φ < 1/T_a [rad/s] (the Otter's safeguard,
    docs/otter_safety.md).

    Numerics: ς's argument is floored at −30, so a_φ ≥ a_lo + (a_max − a_lo)·ς(−30) > 0 and
    B / a_φ is finite: no 0/0 can occur at B = 0 even for extreme weights.

    Args:
        a_max: upper bound of a_φ [m], > 0.
        a_min_time_s: T_a ≥ 0 [s] of the speed-proportional floor a_lo = min(T_a·U, 0.9·a_max)
            (0: the paper's network).
        hidden: widths of the hidden layers.
        activations: activation names per hidden layer ("swish" or "logcosh").
        seed: if given, the weights are initialised from ``torch.Generator().manual_seed(seed)``
            (PyTorch's default ``nn.Linear`` initialisation), independent of the global RNG.
        inputs: ``"paper"`` (x = B and y ∈ ℝ⁴, 5 inputs) or ``"moving"`` (y also holds the
            critical obstacle's relative velocity in the frame of z_o: 7 inputs).
    """

    def __init__(
        self,
        a_max: float = 10.0,
        hidden: Sequence[int] = (30, 30, 10),
        activations: Sequence[str] = ("swish", "swish", "logcosh"),
        seed: int | None = None,
        a_min_time_s: float = 0.0,
        inputs: str = "paper",
    ) -> None:
        super().__init__()
        if inputs not in INPUTS:
            raise ValueError(f"saturation.inputs must be one of {sorted(INPUTS)}, got {inputs!r}")
        self.inputs = inputs
        self.y_dim = INPUTS[inputs]
        if not math.isfinite(a_max) or a_max <= 0:
            raise ValueError(f"saturation.a_max must be positive and finite, got {a_max}")
        if not (math.isfinite(a_min_time_s) and a_min_time_s >= 0.0):
            raise ValueError(f"saturation.a_min_time_s must be >= 0, got {a_min_time_s}")
        if len(hidden) != len(activations):
            raise ValueError(
                f"saturation.hidden ({len(hidden)} layers) and saturation.activations "
                f"({len(activations)}) must have the same length"
            )
        unknown = [a for a in activations if a not in _ACTIVATIONS]
        if unknown:
            raise ValueError(f"unknown activation(s) {unknown}; choose from {sorted(_ACTIVATIONS)}")
        self.a_max = float(a_max)
        self.a_min_time_s = float(a_min_time_s)
        self.hidden = tuple(int(h) for h in hidden)
        self.activations = tuple(activations)
        layers: list[nn.Module] = []
        width = 1 + self.y_dim
        for h, act in zip(self.hidden, self.activations, strict=True):
            layers += [nn.Linear(width, h), _ACTIVATIONS[act]()]
            width = h
        layers.append(nn.Linear(width, 1))
        self.net = nn.Sequential(*layers)
        if seed is not None:
            self.reset_parameters(seed)

    def reset_parameters(self, seed: int) -> None:
        """Re-initialise all weights reproducibly from ``seed`` (default ``nn.Linear`` scheme)."""
        gen = torch.Generator().manual_seed(int(seed))
        for m in self.net:
            if isinstance(m, nn.Linear):
                bound = 1.0 / math.sqrt(m.in_features)
                with torch.no_grad():
                    m.weight.uniform_(-bound, bound, generator=gen)
                    m.bias.uniform_(-bound, bound, generator=gen)

    def a_phi(self, B: Tensor, y: Tensor) -> Tensor:
        """The network a_φ(x = B, y) ∈ (a_lo, a_max) [m], shape (...)."""
        x = torch.cat((B.unsqueeze(-1), y), dim=-1)
        first = self.net[0]
        assert isinstance(first, nn.Linear)
        out = self.net(x.to(first.weight.dtype)).squeeze(-1).to(B.dtype)
        scaled = torch.sigmoid(out.clamp(min=-30.0))
        if self.a_min_time_s:
            speed = _speed(y).to(B.dtype)
            lo = torch.clamp(self.a_min_time_s * speed, max=A_LO_CAP * self.a_max)
            return lo + (self.a_max - lo) * scaled
        return self.a_max * scaled

    def forward(self, B: Tensor, y: Tensor | None = None, offset: float = 0.0) -> Tensor:
        if y is None:
            raise ValueError("NeuralSaturation needs the extra input y = (z_o body (2), ν₁, ν₂)")
        x = B / self.a_phi(B, y)
        return torch.tanh(x + offset if offset else x)

    def extra_repr(self) -> str:
        return (
            f"a_max={self.a_max:g}, a_min_time_s={self.a_min_time_s:g}, hidden={self.hidden}, "
            f"activations={self.activations}, inputs={self.inputs}"
        )
