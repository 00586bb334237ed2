"""Safety and tracking metrics computed from trajectories (true obstacle radii, no margin)."""

from __future__ import annotations

from torch import Tensor

from safeguard_nn.geometry.plane import safe_norm

__all__ = ["clearance", "min_clearance"]


def clearance(p: Tensor, obstacles: Tensor) -> Tensor:
    """Signed clearance min_k(|p − p_o,k| − r_k) [m] (negative: inside), shape (N, S).

    Args:
        p: positions (N, S, 2) [m].
        obstacles: (S, K, 3) rows (north, east, radius) [m].
    """
    d = safe_norm(p.unsqueeze(-2) - obstacles[..., :2]) - obstacles[..., 2]
    return d.min(dim=-1).values


def min_clearance(p: Tensor, obstacles: Tensor) -> Tensor:
    """Minimum over time of :func:`clearance`, per scenario (S,) [m]."""
    return clearance(p, obstacles).min(dim=0).values
