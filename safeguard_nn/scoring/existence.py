"""The hypotheses of the moving-obstacle guarantee, per encounter (docs/moving_obstacles.md).

Theorem 2 for moving obstacles (the unicycle) holds on an encounter when

- **(M1) slower obstacles**: every obstacle is slower than the vehicle, |w_k| < v
  (:func:`slower_obstacles`); then the threshold of κ is feasible wherever B ≤ 0, for any σ;
- **(M2) disjoint discs**: the closures of the discs stay pairwise disjoint over the horizon
  (:func:`disjoint_discs`): then near one disc's boundary every other disc's barrier is
  strictly negative and the selected obstacle is the one whose boundary is near.

The Otter's version (Proposition 1 with moving obstacles) needs z_oᵀw < U cos ē on the boundary
instead of (M1): :func:`slower_obstacles` with ``factor = cos ē`` checks the sufficient
|w_k| < U cos ē at the encounter's speed setpoint U. Encounters where a hypothesis fails are
counted and shown by the studies, never dropped. Duplicated rows (the padding of
:func:`~safeguard_nn.scenarios.encounter_set.encounter_scenario_set`) are one obstacle.
"""

from __future__ import annotations

import torch
from torch import Tensor

from safeguard_nn.scenarios.sets import ScenarioSet

__all__ = ["disjoint_discs", "slower_obstacles"]


def slower_obstacles(sc: ScenarioSet, factor: float = 1.0) -> Tensor:
    """(S,) bool: every obstacle's speed |w_k| is below ``factor`` × the encounter's speed."""
    speed = torch.linalg.vector_norm(sc.obstacle_velocity, dim=-1)  # (S, K)
    return (speed < factor * sc.speed.unsqueeze(-1)).all(dim=-1)


def disjoint_discs(sc: ScenarioSet, horizon_s: float) -> Tensor:
    """(S,) bool: the closures of every two distinct discs stay apart for t ∈ [0, horizon_s].

    For discs i, j the centre distance |Δc + tΔw| is smallest at t* = clamp(−Δcᵀ Δw / |Δw|²,
    0, T); the pair is disjoint when that distance exceeds r_i + r_j.
    """
    obs, w = sc.obstacles, sc.obstacle_velocity
    k = obs.shape[1]
    ok = torch.ones(len(sc), dtype=torch.bool)
    for i in range(k):
        for j in range(i + 1, k):
            same = (obs[:, i] == obs[:, j]).all(-1) & (w[:, i] == w[:, j]).all(-1)
            dc = obs[:, j, :2] - obs[:, i, :2]
            dw = w[:, j] - w[:, i]
            dw2 = (dw * dw).sum(-1)
            t = torch.where(dw2 > 0, -(dc * dw).sum(-1) / dw2.clamp(min=1e-300), 0.0)
            t = t.clamp(0.0, float(horizon_s))
            gap = torch.linalg.vector_norm(dc + t.unsqueeze(-1) * dw, dim=-1)
            ok &= same | (gap > obs[:, i, 2] + obs[:, j, 2])
    return ok
