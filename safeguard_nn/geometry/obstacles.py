"""Clearance to the obstacles and the one definition of "entered" (true radii, no margin).

- **Clearance** is min over the obstacles of |p − p_o| − r [m] with the *true* radius r
  (``guidance.safety_margin_m`` only inflates the radius inside the guidance law); negative
  inside an obstacle.
- **Moving obstacles** (constant velocity): obstacle k's centre at time t is
  c_k + t·w_k (:func:`discs_at`); the clearance at output time tᵢ is taken to the discs at tᵢ.
- A scenario has **entered** an obstacle when its minimum clearance is below
  −:data:`ENTRY_TOLERANCE_M` (1 µm). The tolerance absorbs the integrator's error on a
  trajectory that, in exact arithmetic, touches the boundary (Theorem 2 allows B → 0): a
  fixed-step rk4 solution grazes it by ~1e-7 m. Training logs, ``metrics.json``, the run-time
  guards and the safety report all count entries with :func:`entered`.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import torch
from torch import Tensor

from safeguard_nn.geometry.plane import safe_norm

__all__ = [
    "ENTRY_TOLERANCE_M",
    "clearance",
    "discs_at",
    "discs_at_clock",
    "entered",
    "min_clearance",
]

#: A clearance below −ENTRY_TOLERANCE_M [m] counts as an entry into the obstacle.
ENTRY_TOLERANCE_M = 1e-6


def discs_at(obstacles: Tensor, velocity: Tensor | None, t: Tensor) -> Tensor:
    """The discs (..., S, K, 3) at times t: centres c + t·w, radii unchanged.

    Args:
        obstacles: (S, K, 3) rows (north, east, radius) at t = 0 [m].
        velocity: (S, K, 2) constant NED velocities w [m/s], or None (static: ``obstacles``).
        t: times [s] of any shape (...); the result has shape (..., S, K, 3).
    """
    if velocity is None:
        return obstacles
    tt = t.to(obstacles.dtype)[..., None, None, None]
    centres = obstacles[..., :2] + tt * velocity.to(obstacles.dtype)
    return torch.cat((centres, obstacles[..., 2:].expand_as(centres[..., :1])), dim=-1)


def discs_at_clock(obstacles: Tensor, velocity: Tensor, clock: Tensor) -> Tensor:
    """The discs (..., S, K, 3) of each scenario at its own time: centres c + t_s·w, radii
    unchanged (the guidance law at a state's clock, the environments' per-slot time).

    Args:
        obstacles: (S, K, 3) rows (north, east, radius) at t = 0 [m].
        velocity: (S, K, 2) constant NED velocities w [m/s].
        clock: times t_s [s] (..., S), one per scenario.
    """
    centres = obstacles[..., :2] + clock[..., None, None] * velocity
    return torch.cat((centres, obstacles[..., 2:].expand_as(centres[..., :1])), -1)


def clearance(
    p: Tensor, obstacles: Tensor, velocity: Tensor | None = None, t: Tensor | None = None
) -> Tensor:
    """Signed clearance min_k(|p − p_o,k(t)| − r_k) [m] (negative: inside), shape (N, S).

    Args:
        p: positions (N, S, 2) [m].
        obstacles: (S, K, 3) rows (north, east, radius) [m] (the discs at t = 0).
        velocity: (S, K, 2) obstacle velocities [m/s], or None (static obstacles).
        t: the output times (N,) [s] of ``p``; needed with ``velocity``.
    """
    if velocity is not None:
        if t is None:
            raise ValueError("clearance to moving obstacles needs the output times t")
        discs = discs_at(obstacles, velocity, t)  # (N, S, K, 3)
    else:
        discs = obstacles
    d = safe_norm(p.unsqueeze(-2) - discs[..., :2]) - discs[..., 2]
    return d.min(dim=-1).values


def min_clearance(
    p: Tensor, obstacles: Tensor, velocity: Tensor | None = None, t: Tensor | None = None
) -> Tensor:
    """Minimum over time of :func:`clearance`, per scenario (S,) [m]."""
    return clearance(p, obstacles, velocity, t).min(dim=0).values


A = TypeVar("A", Tensor, np.ndarray)


def entered(min_clearance_m: A) -> A:
    """Whether each clearance [m] is an entry: below −:data:`ENTRY_TOLERANCE_M`, or NaN.

    Works elementwise on a tensor or a numpy array and returns a boolean one of the same kind.
    """
    return ~(min_clearance_m >= -ENTRY_TOLERANCE_M)
