"""The whole-encounter objective (``loss.kind=encounter``): what the manoeuvre costs, not σ's gate.

The paper's loss (25)–(28) (:mod:`safeguard_nn.scoring.loss`) counts a sample only outside the
nominal set 𝒩 (eq. 19), and 𝒩 depends on σ: its minimiser is the steepest admissible σ, and
two safeguards cannot be compared by it. This objective is a function of the trajectory
alone, over the whole horizon (the return to the path included), per scenario:

    J = w_xt ∫ ε₂² dt  +  w_turn ∫ ω² dt  +  w_cpa · max(0, d_cpa − CPA)²
        + w_apparent · max(0, χ_app − Δχ)²  +  c_entry · Σ_k depth_k²

- ε₂ the cross-track error [m], ω the turn rate in °/s, ∫ the sum over the samples k ≥ 1
  times the sample spacing Δt (so J does not change with the number of output samples);
- CPA the closest point of approach, the minimum clearance |p − p_o| − r over the samples k ≥ 1
  (true radius) [m]: passing nearer than ``d_cpa`` costs (the passing-distance margin that
  SB-MPC and COLAV evaluators score);
- Δχ the largest |course over ground − path direction| over the samples within
  ``apparent_range_m`` of an obstacle's boundary: an evasive course change smaller than
  ``apparent_deg`` is not readily apparent (COLREG Rule 8(b)); 0 where no sample comes that near;
- depth = max(0, −clearance) [m], the penetration term of :mod:`~safeguard_nn.scoring.loss`.

Hand-computed reference: ``tests/test_encounter_objective.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from safeguard_nn.geometry.obstacles import clearance
from safeguard_nn.geometry.plane import ssa

__all__ = ["EncounterBreakdown", "EncounterWeights", "encounter_objective", "penetration_cost"]


def penetration_cost(clearance_m: Tensor, weight: float) -> Tensor:
    """weight·Σ_k max(0, −clearance_k)² over the samples (dim 0) [1/m² · m²]: the squared depth
    inside an obstacle, the penetration term of both objectives."""
    depth = torch.clamp(-clearance_m, min=0.0)
    return weight * (depth * depth).sum(dim=0)


@dataclass(frozen=True)
class EncounterWeights:
    """Weights and thresholds of the whole-encounter objective (SI; turn rate in °/s).

    Attributes:
        w_xt: weight of ∫ε₂² dt [1/(m²·s)].
        w_turn: weight of ∫ω² dt, ω in °/s [1/((°/s)²·s)].
        w_cpa: weight of the squared CPA shortfall [1/m²].
        d_cpa_m: passing distance below which the CPA term acts [m].
        w_apparent: weight of the squared shortfall of the course change [1/°²].
        apparent_deg: smallest readily apparent course change [°].
        apparent_range_m: clearance within which the course change is measured [m].
        c_entry: weight of the squared penetration depth [1/m²] (summed over samples).
    """

    w_xt: float = 1.0
    w_turn: float = 0.1
    w_cpa: float = 100.0
    d_cpa_m: float = 2.0
    w_apparent: float = 1.0
    apparent_deg: float = 20.0
    apparent_range_m: float = 10.0
    c_entry: float = 10_000.0

    def __post_init__(self) -> None:
        for name in (
            "w_xt",
            "w_turn",
            "w_cpa",
            "d_cpa_m",
            "w_apparent",
            "apparent_deg",
            "apparent_range_m",
            "c_entry",
        ):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"loss.{name} must be finite and >= 0, got {value}")


@dataclass(frozen=True)
class EncounterBreakdown:
    """The objective and its parts; per-scenario tensors (S,).

    Attributes:
        total: Σ over scenarios of J (scalar).
        cross_track, turn_rate, cpa, apparent, entry: the five terms per scenario.
        per_scenario: J per scenario.
        cpa_m: the CPA (minimum clearance) per scenario [m].
    """

    total: Tensor
    cross_track: Tensor
    turn_rate: Tensor
    cpa: Tensor
    apparent: Tensor
    entry: Tensor
    per_scenario: Tensor
    cpa_m: Tensor


def encounter_objective(
    t: Tensor,
    p: Tensor,
    cross_track: Tensor,
    turn_rate: Tensor,
    course: Tensor,
    path_course: Tensor,
    obstacles: Tensor | None,
    weights: EncounterWeights,
    obstacle_velocity: Tensor | None = None,
) -> EncounterBreakdown:
    """J of the module docstring on N output samples of S trajectories.

    Args:
        t: output times (N,) [s], uniformly spaced.
        p: positions (N, S, 2) [m].
        cross_track: ε₂ (N, S) [m].
        turn_rate: ω (N, S) [rad/s].
        course: course over ground (N, S) [rad].
        path_course: the path's direction at each sample's path point p_r(θ), (N, S) [rad].
        obstacles: (S, K, 3) true discs, or None (then the CPA, apparent and entry terms are 0).
        weights: the weights.
        obstacle_velocity: (S, K, 2) constant obstacle velocities [m/s], or None (static).
    """
    dt = (t[1] - t[0]).to(p.dtype) if t.numel() > 1 else torch.ones((), dtype=p.dtype)
    eps = cross_track[1:]
    omega = torch.rad2deg(turn_rate[1:])
    xt = weights.w_xt * (eps * eps).sum(dim=0) * dt
    turn = weights.w_turn * (omega * omega).sum(dim=0) * dt
    zero = torch.zeros_like(xt)
    if obstacles is None:
        cpa_m = torch.full_like(xt, math.inf)
        return EncounterBreakdown((xt + turn).sum(), xt, turn, zero, zero, zero, xt + turn, cpa_m)
    w = None if obstacle_velocity is None else obstacle_velocity.to(p.dtype)
    c = clearance(p[1:], obstacles.to(p.dtype), w, t[1:].to(p.dtype))  # (N−1, S)
    cpa_m = c.min(dim=0).values
    short = torch.clamp(weights.d_cpa_m - cpa_m, min=0.0)
    cpa = weights.w_cpa * short * short
    deviation = torch.rad2deg(ssa(course[1:] - path_course[1:])).abs()
    near = c < weights.apparent_range_m
    change = torch.where(near, deviation, torch.zeros_like(deviation)).max(dim=0).values
    lack = torch.where(near.any(dim=0), torch.clamp(weights.apparent_deg - change, min=0.0), zero)
    apparent = weights.w_apparent * lack * lack
    entry = penetration_cost(c, weights.c_entry)
    per = xt + turn + cpa + apparent + entry
    return EncounterBreakdown(per.sum(), xt, turn, cpa, apparent, entry, per, cpa_m)
