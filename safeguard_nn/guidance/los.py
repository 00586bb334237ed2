"""Line-of-sight guidance with path-parameter update, eqs. (5)–(9) of the paper.

All functions are batched over leading dimensions; planar vectors have a trailing dim of 2.
Units: positions and the lookahead distance Δ in metres, speeds in m/s, μ in 1/s per (m·|p_r'|),
the path parameter θ in the path's own unit (metres for every path in
:mod:`safeguard_nn.geometry.paths`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from safeguard_nn.geometry.paths import Path
from safeguard_nn.geometry.plane import dot, rotate, rotate_T

__all__ = [
    "NominalGuidance",
    "los_course",
    "los_vector",
    "nominal_guidance",
    "path_errors",
    "path_errors_at",
    "path_speed",
    "theta_rate",
]


def path_errors(p: Tensor, p_r: Tensor, tau: Tensor) -> Tensor:
    """Along- and cross-track errors ε = R(τ)ᵀ (p − p_r), eq. (5); shape (..., 2) [m]."""
    return rotate_T(tau, p - p_r)


def path_errors_at(path: Path, p: Tensor, theta: Tensor) -> Tensor:
    """ε of eq. (5) at positions p (..., S, 2) [m] and path parameters θ (..., S) of ``path``."""
    p_r, _, tau = _path_frame(path, theta)
    return path_errors(p, p_r, tau)


def _path_frame(path: Path, theta: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """p_r(θ), p_r'(θ) and the unit tangent τ(θ) of eq. (2)."""
    p_r, dp_r = path.evaluate(theta)
    return p_r, dp_r, dp_r / dp_r.norm(dim=-1, keepdim=True)


def los_vector(eps2: Tensor, lookahead: float | Tensor) -> Tensor:
    """Line-of-sight vector z_Δ = (Δ, −ε₂)/√(Δ² + ε₂²), eq. (7); unit vector (..., 2)."""
    delta = torch.ones_like(eps2) * lookahead  # a real tensor, not an expanded scalar view
    z = torch.stack((delta, -eps2), dim=-1)
    return z * torch.rsqrt(delta * delta + eps2 * eps2).unsqueeze(-1)


def los_course(z_delta: Tensor, tau: Tensor) -> Tensor:
    """Nominal course κ̄ = R(z_Δ) τ, eq. (6); unit vector (..., 2)."""
    return rotate(z_delta, tau)


def path_speed(v: Tensor, dp_r: Tensor) -> Tensor:
    """Speed assignment v_s = v / |p_r'(θ)|, eq. (8) [θ-units/s]."""
    return v / dp_r.norm(dim=-1)


def theta_rate(
    z_delta: Tensor, v_s: Tensor, p: Tensor, p_r: Tensor, dp_r: Tensor, mu: float | Tensor
) -> Tensor:
    """Path-parameter update θ̇ = e₁ᵀ z_Δ v_s + μ (p − p_r)ᵀ p_r', eq. (9)."""
    return z_delta[..., 0] * v_s + mu * dot(p - p_r, dp_r)


@dataclass(frozen=True)
class NominalGuidance:
    """Everything the nominal LOS law computes at one state (all batched, shapes (...)/(..., 2)).

    Attributes:
        p_r: path point p_r(θ) [m].
        tau: unit tangent τ(θ), eq. (2).
        eps: (along-track, cross-track) error ε [m], eq. (5).
        z_delta: LOS vector z_Δ, eq. (7).
        course: nominal course κ̄ (unit vector), eq. (6).
        theta_dot: path-parameter rate θ̇, eq. (9).
    """

    p_r: Tensor
    tau: Tensor
    eps: Tensor
    z_delta: Tensor
    course: Tensor
    theta_dot: Tensor


def nominal_guidance(
    path: Path,
    p: Tensor,
    theta: Tensor,
    v: Tensor,
    lookahead: float | Tensor,
    mu: float | Tensor,
) -> NominalGuidance:
    """Evaluate the LOS law (6) with update law (9) for a batch of scenarios.

    Args:
        path: batch of S reference paths.
        p: NED position [m], shape (..., S, 2).
        theta: path parameter, shape (..., S).
        v: speed over ground [m/s], shape broadcastable to (..., S).
        lookahead: Δ > 0 [m].
        mu: gradient-feedback gain μ ≥ 0.
    """
    p_r, dp_r, tau = _path_frame(path, theta)
    eps = path_errors(p, p_r, tau)
    z_delta = los_vector(eps[..., 1], lookahead)
    course = los_course(z_delta, tau)
    v_s = path_speed(v, dp_r)
    return NominalGuidance(
        p_r, tau, eps, z_delta, course, theta_rate(z_delta, v_s, p, p_r, dp_r, mu)
    )
