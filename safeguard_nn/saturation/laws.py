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
    "A_FLOOR_MIN_M",
    "A_LO_CAP",
    "FLOORS",
    "OUTPUTS",
    "LogCosh",
    "NeuralSaturation",
    "Saturation",
    "Swish",
    "TanhSaturation",
    "approach_speed",
    "log_cosh",
    "slope_floor",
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

    def forward(
        self,
        B: Tensor,
        y: Tensor | None = None,
        offset: float = 0.0,
        approach: Tensor | None = None,
    ) -> Tensor:
        """σ = tanh(B / a(B, y) + offset); ``offset`` c ≥ 0 shifts σ(0) to tanh(c) (the Otter's
        safeguard, :func:`~safeguard_nn.guidance.kappa.boundary_offset`; 0: eqs. 20–21).
        ``approach``: the approach speed Ḃ [m/s] of the approach floor where the caller knows
        it better than y (a moving obstacle, :func:`slope_floor`); None: from y."""
        raise NotImplementedError

    def slope_bound(self, speed: Tensor) -> Tensor:
        """An upper bound ā [m] on the slope parameter a(B, y) at speeds ≤ ``speed`` (...),
        for any state: σ ≥ tanh(B/ā) wherever B > 0 (and the offset is ≥ 0)."""
        raise NotImplementedError


class TanhSaturation(Saturation):
    """σ(B) = tanh(B / a), eq. (20), with slope parameter a > 0 [m].

    With ``a_min_time_s`` = T_a > 0 the slope parameter is max(a, a_lo(y)), the same
    state-dependent floor as :class:`NeuralSaturation` (:func:`slope_floor`: ``floor="speed"``
    T_a·U, ``floor="approach"`` T_a·max(Ḃ, 0) with Ḃ the approach speed; the Otter's
    safeguards, docs/otter_safety.md); T_a = 0 is eq. (20).
    """

    a: Tensor

    def __init__(self, a: float = 3.0, a_min_time_s: float = 0.0, floor: str = "speed") -> None:
        super().__init__()
        if not math.isfinite(a) or a <= 0:
            raise ValueError(f"saturation.a must be positive and finite, got {a}")
        _check_floor(a_min_time_s, floor)
        self.register_buffer("a", torch.tensor(float(a), dtype=torch.float64))
        self.a_min_time_s = float(a_min_time_s)
        self.floor = floor

    def forward(
        self,
        B: Tensor,
        y: Tensor | None = None,
        offset: float = 0.0,
        approach: Tensor | None = None,
    ) -> Tensor:
        a = self.a.to(B.dtype)
        if self.a_min_time_s:
            if y is None:
                raise ValueError("a slope floor (a_min_time_s > 0) needs the extra input y")
            lo = slope_floor(y, self.a_min_time_s, self.floor, math.inf, approach)
            a = torch.maximum(a, lo.to(B.dtype))
        x = B / a
        return torch.tanh(x + offset if offset else x)

    def slope_bound(self, speed: Tensor) -> Tensor:
        """max(a, T_a·U) (and the approach floor's least value): Ḃ ≤ U."""
        a = self.a.to(speed.dtype)
        if not self.a_min_time_s:
            return a.expand_as(speed)
        lo = self.a_min_time_s * speed
        if self.floor == "approach":
            lo = lo.clamp(min=A_FLOOR_MIN_M)
        return torch.maximum(a, lo)

    def extra_repr(self) -> str:
        floor = ""
        if self.a_min_time_s:
            floor = f", a_min_time_s={self.a_min_time_s:g}, floor={self.floor}"
        return f"a={float(self.a):g}{floor}"


def _speed(y: Tensor) -> Tensor:
    """U = |(ν₁, ν₂)| from the extra input y = (z_o body (2), ν₁, ν₂), shape (...)."""
    return torch.linalg.vector_norm(y[..., 2:4], dim=-1)


def approach_speed(y: Tensor) -> Tensor:
    """Ḃ = −z_oᵀṗ [m/s] from y, shape (...): how fast the vessel closes on the obstacle.

    y = (z_o in the body frame (2), ν₁, ν₂, ...) gives z_oᵀṗ = z_o,bodyᵀ(ν₁, ν₂) (ν is the
    velocity over ground in the body frame). With the moving-obstacle inputs (``inputs="moving"``,
    y[4] = z_oᵀ(w − ṗ)) it is the relative approach speed −z_oᵀ(ṗ − w) = y[4].
    """
    if y.shape[-1] > 4:
        return y[..., 4]
    return -(y[..., 0] * y[..., 2] + y[..., 1] * y[..., 3])


#: Choices of the slope floor a_lo(y) (:func:`slope_floor`).
FLOORS = ("speed", "approach")

#: Smallest slope floor [m] of ``floor="approach"`` (where the vessel does not approach).
A_FLOOR_MIN_M = 0.3


def slope_floor(
    y: Tensor, a_min_time_s: float, floor: str, cap: float, approach: Tensor | None = None
) -> Tensor:
    """The floor a_lo(y) [m] of the slope parameter, shape (...).

    ``"speed"`` (the issue-17 Otter safeguard): a_lo = T_a·U, the worst case Ḃ = U.
    ``"approach"``: a_lo = max(T_a·max(Ḃ, 0), :data:`A_FLOOR_MIN_M`), Ḃ from
    :func:`approach_speed`. For a fixed a, σ = tanh(B/a + c) turns the course command
    *outward* (towards z_o) at √(1 − σ²)·Ḃ/a ≤ max(Ḃ, 0)/a (docs/otter_safety.md; the change
    of a itself adds a term that vanishes on the boundary), so either floor bounds that rate by
    1/T_a; the approach floor does it at the actual Ḃ, so that σ may be steep where the vessel
    passes tangentially or moves away. Both are capped at ``cap``. ``approach``: Ḃ given by the
    caller (the relative approach speed −z_oᵀ(ṗ − w) to a moving obstacle, which y's paper
    inputs do not hold); None takes :func:`approach_speed` of y.
    """
    if floor == "speed":
        lo = a_min_time_s * _speed(y)
    else:
        bdot = approach_speed(y) if approach is None else approach.to(y.dtype)
        lo = torch.clamp(a_min_time_s * bdot, min=A_FLOOR_MIN_M)
    return torch.clamp(lo, max=cap)


def _check_floor(a_min_time_s: float, floor: str) -> None:
    if not (math.isfinite(a_min_time_s) and a_min_time_s >= 0.0):
        raise ValueError(f"safeguard.a_min_time_s must be >= 0, got {a_min_time_s}")
    if floor not in FLOORS:
        raise ValueError(f"safeguard.floor must be one of {FLOORS}, got {floor!r}")


_ACTIVATIONS: dict[str, type[nn.Module]] = {"swish": Swish, "logcosh": LogCosh}

#: Largest speed-proportional floor of a_φ, as a fraction of a_max (:class:`NeuralSaturation`).
A_LO_CAP = 0.9


def _algebraic_step(o: Tensor) -> Tensor:
    """g(o) = ½(1 + o/√(1 + o²)) ∈ (0, 1), evaluated without cancellation for o ≪ 0, where
    1 + o/r = 1/(r(r − o)), r = √(1 + o²)."""
    r = torch.sqrt(1.0 + o * o)
    neg = o.clamp(max=0.0)  # the unselected branch stays finite (no 0·inf in the backward)
    rn = torch.sqrt(1.0 + neg * neg)
    return torch.where(o < 0, 0.5 / (rn * (rn - neg)), 0.5 + 0.5 * o / r)


#: Output maps of :class:`NeuralSaturation` from the last layer's value o to a_φ ∈ (a_lo, a_max).
OUTPUTS = ("algebraic", "logistic")


class NeuralSaturation(Saturation):
    """σ_φ(x, y) = tanh(x / a_φ(x, y)) with a neural a_φ ∈ (a_lo, a_max), eq. (21), §4.3.

    The default network is the paper's: inputs (x = B, y) ∈ ℝ⁵, hidden layers of widths 30, 30 and
    10 with swish, swish and log(cosh) activations, then one linear output o mapped onto
    (a_lo, a_max) by ``output``:

    - ``"algebraic"``: a_φ = a_lo + R·g(o), g(o) = ½(1 + o/√(1 + o²)), R = a_max − a_lo. Its
      gradient ∂a_φ/∂o = R/(2(1 + o²)^{3/2}) is positive for every o and decays only
      algebraically below the floor (5·10⁻⁷·R at o = −100), so Adam, whose step does not depend
      on the gradient's scale, still moves a network off its floor. (A softplus or logistic map
      decays like e^o: at o = −50 the gradient, 2·10⁻²² R, is below Adam's ε and the network is
      dead; measured in docs/otter_safety.md.) The output bias starts at g⁻¹(``init_a_m``/R₀),
      R₀ = 0.9·a_max, and the output weights at a tenth of PyTorch's default, so a fresh network
      starts about ``init_a_m`` above its floor, inside the range.
    - ``"logistic"`` (the paper's, and the checkpoints of issue 17): a_lo + R·ς(max(o, −30));
      its gradient is exactly 0 below o = −30 and ≈ e^o above, so a network driven there stays.

    The floor a_lo(y) (:func:`slope_floor`, ``floor``, rate ``a_min_time_s`` = T_a) is capped at
    0.9·a_max; T_a = 0 (the paper's network) gives a_lo = 0, where the logistic map's clamp
    keeps a_φ > 0. Because a_φ > 0, σ_φ(x, y)·x > tanh(x / a_max)·x > 0 for x ≠ 0 (eq. 22) for
    *any* weights; a_φ ≥ a_lo bounds the rate at which σ_φ turns the course command by 1/T_a
    (the Otter's safeguards, docs/otter_safety.md).

    Args:
        a_max: upper bound of a_φ [m], > 0.
        a_min_time_s: T_a ≥ 0 [s] of the floor (0: the paper's network).
        hidden: widths of the hidden layers.
        activations: activation names per hidden layer ("swish" or "logcosh").
        seed: if given, the weights are initialised from ``torch.Generator().manual_seed(seed)``
            (PyTorch's default ``nn.Linear`` initialisation, output layer as above),
            independent of the global RNG.
        inputs: ``"paper"`` (x = B and y ∈ ℝ⁴, 5 inputs) or ``"moving"`` (y also holds the
            critical obstacle's relative velocity in the frame of z_o: 7 inputs).
        floor: ``"speed"`` (a_lo = T_a·U) or ``"approach"`` (a_lo = T_a·max(Ḃ, 0), at least
            :data:`A_FLOOR_MIN_M`), :func:`slope_floor`.
        output: ``"algebraic"`` or ``"logistic"`` (above).
        init_a_m: about a_φ − a_lo of a fresh ``algebraic`` network [m], in (0, 0.9·a_max).
    """

    def __init__(
        self,
        a_max: float = 10.0,
        hidden: Sequence[int] = (30, 30, 10),
        activations: Sequence[str] = ("swish", "swish", "logcosh"),
        seed: int | None = None,
        a_min_time_s: float = 0.0,
        inputs: str = "paper",
        floor: str = "speed",
        output: str = "logistic",
        init_a_m: float = 2.0,
    ) -> None:
        super().__init__()
        if inputs not in INPUTS:
            raise ValueError(f"saturation.inputs must be one of {sorted(INPUTS)}, got {inputs!r}")
        self.inputs = inputs
        self.y_dim = INPUTS[inputs]
        if not math.isfinite(a_max) or a_max <= 0:
            raise ValueError(f"saturation.a_max must be positive and finite, got {a_max}")
        _check_floor(a_min_time_s, floor)
        if output not in OUTPUTS:
            raise ValueError(f"safeguard.output must be one of {OUTPUTS}, got {output!r}")
        if output == "algebraic" and not 0.0 < init_a_m < A_LO_CAP * a_max:
            raise ValueError(f"saturation.init_a_m must be in (0, 0.9 a_max), got {init_a_m}")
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
        self.floor = floor
        self.output = output
        self.init_a_m = float(init_a_m)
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
        else:
            self._start_output()

    def _start_output(self) -> None:
        """The ``algebraic`` map's start: output weights ×0.1, bias g⁻¹(init/(0.9 a_max))."""
        last = self.net[-1]
        if self.output == "algebraic" and isinstance(last, nn.Linear):
            u = 2.0 * self.init_a_m / (A_LO_CAP * self.a_max) - 1.0  # g(o) = init/R₀
            with torch.no_grad():
                last.weight.mul_(0.1)
                last.bias.fill_(u / math.sqrt(1.0 - u * u))

    def reset_parameters(self, seed: int) -> None:
        """Re-initialise all weights reproducibly from ``seed`` (default ``nn.Linear`` scheme;
        with ``output="algebraic"`` the output layer starts as described in the class)."""
        gen = torch.Generator().manual_seed(int(seed))
        for m in self.net:
            if isinstance(m, nn.Linear):
                bound = 1.0 / math.sqrt(m.in_features)
                with torch.no_grad():
                    m.weight.uniform_(-bound, bound, generator=gen)
                    m.bias.uniform_(-bound, bound, generator=gen)
        self._start_output()

    def a_phi(self, B: Tensor, y: Tensor, approach: Tensor | None = None) -> Tensor:
        """The network a_φ(x = B, y) ∈ (a_lo, a_max) [m], shape (...); ``approach`` as in
        :func:`slope_floor`."""
        x = torch.cat((B.unsqueeze(-1), y), dim=-1)
        first = self.net[0]
        assert isinstance(first, nn.Linear)
        out = self.net(x.to(first.weight.dtype)).squeeze(-1).to(B.dtype)
        if self.a_min_time_s:
            cap = A_LO_CAP * self.a_max
            lo = slope_floor(y, self.a_min_time_s, self.floor, cap, approach).to(B.dtype)
        else:
            lo = torch.zeros_like(out)
        span = self.a_max - lo
        if self.output == "algebraic":  # ≥ 1 mm where a_lo = 0
            a = lo + span * _algebraic_step(out)
            return a if self.a_min_time_s else a.clamp(min=1e-3)
        return lo + span * torch.sigmoid(out.clamp(min=-30.0))

    def forward(
        self,
        B: Tensor,
        y: Tensor | None = None,
        offset: float = 0.0,
        approach: Tensor | None = None,
    ) -> Tensor:
        if y is None:
            raise ValueError("NeuralSaturation needs the extra input y = (z_o body (2), ν₁, ν₂)")
        x = B / self.a_phi(B, y, approach)
        return torch.tanh(x + offset if offset else x)

    def slope_bound(self, speed: Tensor) -> Tensor:
        """a_max: a_φ < a_max for any weights and any input."""
        return torch.full_like(speed, self.a_max)

    def extra_repr(self) -> str:
        return (
            f"a_max={self.a_max:g}, a_min_time_s={self.a_min_time_s:g}, floor={self.floor}, "
            f"output={self.output}, hidden={self.hidden}, activations={self.activations}, "
            f"inputs={self.inputs}"
        )
