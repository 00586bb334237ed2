"""Avoidability oracle for the unicycle (eq. 1): can *any* course manoeuvre avoid the discs?

The unicycle moves at its constant speed U and turns instantly, so every course is admissible
at every time. An encounter is **avoidable** when one manoeuvre of a small family keeps it
outside every disc over the horizon (:func:`~safeguard_nn.geometry.obstacles.entered` false on
the exact minimum distance); the discs move at their constant velocities (static: zero):

1. **one course**: course θ from t = 0 for the whole horizon, θ on a grid of ``headings``;
2. **two legs**: course θ₁ for T₁ ∈ ``first_leg_s``, then θ₂ to the horizon, θ₁ and θ₂ on a
   grid of ``coarse`` headings (only for the encounters the first stage left undecided).

Along a straight leg the relative position to a disc's centre is Δ + (U·e_θ − w)·t, so the
closest approach on the leg is exact (no time grid): t* = clamp(−Δᵀv/|v|², 0, T). A witness
proves avoidability; its absence means no manoeuvre of the family avoids, a conservative verdict
(a curved escape could still exist), which the studies list as "unavoidable by the oracle", never
drop. docs/moving_obstacles.md. The Otter's oracle is :mod:`safeguard_nn.scoring.avoidability`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

from safeguard_nn.geometry.obstacles import entered
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.avoidability import Avoidability

__all__ = ["FIRST_LEG_S", "unicycle_avoidability"]

#: First-leg durations T₁ [s] of the two-leg manoeuvres.
FIRST_LEG_S = (1.0, 2.0, 4.0, 8.0, 16.0)


def _leg_clearance(rel: Tensor, velocity: Tensor, radius: Tensor, duration: float) -> Tensor:
    """min over t ∈ [0, duration] of |rel + velocity·t| − radius, exact, then min over discs.

    rel (..., K, 2) [m] the own position relative to each disc's centre at the leg's start,
    velocity (..., K, 2) [m/s] the relative velocity, radius (K) or broadcastable [m]."""
    speed2 = (velocity * velocity).sum(-1)
    t = (-(rel * velocity).sum(-1) / speed2.clamp(min=1e-300)).clamp(0.0, duration)
    closest = rel + velocity * t.unsqueeze(-1)
    return (torch.linalg.vector_norm(closest, dim=-1) - radius).min(dim=-1).values


def _directions(n: int, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
    theta = torch.arange(n, dtype=dtype) * (2.0 * math.pi / n)
    return theta, torch.stack((torch.cos(theta), torch.sin(theta)), dim=-1)  # NED: (north, east)


def unicycle_avoidability(
    sc: ScenarioSet,
    horizon_s: float,
    headings: int = 360,
    first_leg_s: Sequence[float] = FIRST_LEG_S,
    coarse: int = 72,
) -> Avoidability:
    """The unicycle's verdict per encounter of ``sc`` (module docstring).

    Args:
        sc: the encounters (start, speed, discs at t = 0 and their velocities).
        horizon_s: the horizon T [s] over which the discs must be avoided.
        headings: courses of the one-course family (a grid over 360°).
        first_leg_s: first-leg durations of the two-leg family [s] (those below T).
        coarse: courses of each leg of the two-leg family.
    """
    f64 = torch.float64
    start, speed = sc.start.to(f64), sc.speed.to(f64)
    centre, radius = sc.obstacles[..., :2].to(f64), sc.obstacles[..., 2].to(f64)
    w = sc.obstacle_velocity.to(f64)
    theta, e = _directions(headings, f64)  # (H,), (H, 2)
    rel = (start[:, None, :] - centre)[:, None]  # (S, 1, K, 2)
    v = speed[:, None, None, None] * e[None, :, None, :] - w[:, None]  # (S, H, K, 2)
    one = _leg_clearance(rel, v, radius[:, None], horizon_s)  # (S, H)
    best, j = one.max(dim=1)
    witness = [f"course {math.degrees(float(theta[k])):.0f} deg" for k in j.tolist()]
    clearance_m = best.clone()
    avoidable = ~entered(best)
    undecided = torch.nonzero(~avoidable).flatten()
    legs = [t1 for t1 in first_leg_s if 0.0 < t1 < horizon_s]
    if len(undecided) and legs:
        th2, e2 = _directions(coarse, f64)
        u = undecided
        for t1 in legs:
            c2, k1, k2 = _two_legs(
                start[u], speed[u], centre[u], radius[u], w[u], e2, t1, horizon_s
            )
            for i in torch.nonzero(c2 > clearance_m[u]).flatten().tolist():
                s_idx = int(u[i])
                clearance_m[s_idx] = c2[i]
                a, b = math.degrees(float(th2[k1[i]])), math.degrees(float(th2[k2[i]]))
                witness[s_idx] = f"course {a:.0f} deg for {t1:g} s, then {b:.0f} deg"
        avoidable = ~entered(clearance_m)
    labels = tuple(
        wl if bool(ok) else "" for wl, ok in zip(witness, avoidable.tolist(), strict=True)
    )
    return Avoidability(avoidable=avoidable, clearance_m=clearance_m, witness=labels)


def _two_legs(
    start: Tensor,
    speed: Tensor,
    centre: Tensor,
    radius: Tensor,
    w: Tensor,
    e: Tensor,
    t1: float,
    horizon_s: float,
) -> tuple[Tensor, Tensor, Tensor]:
    """The best two-leg manoeuvre with first leg T₁ = ``t1``: per encounter (U,) its clearance
    (the smaller of the two legs') and the two course indices."""
    rel = (start[:, None, :] - centre)[:, None]  # (U, 1, K, 2)
    v1 = speed[:, None, None, None] * e[None, :, None, :] - w[:, None]  # (U, C, K, 2)
    first = _leg_clearance(rel, v1, radius[:, None], t1)  # (U, C)
    rel2 = rel + v1 * t1  # (U, C, K, 2): relative position at T₁ for each first course
    second = _leg_clearance(rel2[:, :, None], v1[:, None], radius[:, None, None], horizon_s - t1)
    both = torch.minimum(first[:, :, None], second)  # (U, C1, C2)
    flat = both.flatten(1)
    best, idx = flat.max(dim=1)
    k1, k2 = idx // e.shape[0], idx % e.shape[0]
    return best, k1, k2
