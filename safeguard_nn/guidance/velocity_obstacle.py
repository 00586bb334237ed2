"""The velocity-obstacle filter: a course that clears every moving target for good.

For a target disc (centre c, radius R) moving at a constant velocity w and the vehicle at p
moving at the constant velocity V = v·u(χ), the separation is q(t) = c − p − (V − w)t. The
course χ is **clear** of the target when that straight-line motion never brings the vehicle
inside the disc, for all t ≥ 0:

    min_{t ≥ 0} |q − v_rel t| ≥ R,   v_rel = V − w   (the complement of the collision cone),

i.e. |q| ≥ R now, and, where the vehicle closes on the target (qᵀv_rel > 0), the closest
approach of the straight lines |q|² − (qᵀv_rel)²/|v_rel|² ≥ R². The filter keeps the course κ
of the safeguard (eq. 14, with σ_φ: the network still shapes the manoeuvre) where it is clear
of *every* moving target of the encounter at once, and otherwise takes the clear course
nearest to it from a 1° grid of turns from κ (the smaller turn first, starboard first on a
tie); where no grid course is clear of all, the one with the largest worst clearance margin
(the best effort, flagged infeasible).

**Recursive feasibility** (docs/moving_obstacles.md, "The velocity-obstacle filter"): a course
that is clear at time t is clear again at every later time when it is held — the straight
lines are the same, only later — so once one clear course exists, the filter always finds one
(itself or a nearer one), for any σ network and with any number of targets, including discs
that converge on each other. For a vehicle whose course is its command (the unicycle) at
constant speed and targets at constant velocities, the vehicle therefore never enters a target
disc from any state with a clear course (the grid's courses included). Where no clear course
exists at the start, nothing is guaranteed (a target that outruns every escape).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from safeguard_nn.geometry.plane import dot, rotate, unit

__all__ = ["GRID_DEG", "STEP_MARGIN_M", "clear_margin", "velocity_obstacle_filter"]

#: The filter's grid of turns from κ's course [deg]: 0, 1, −1, 2, −2, …, 179, −179, 180.
GRID_DEG = 1.0
#: Added to every target's radius in the filter [m]: within an integrator step the course is
#: re-chosen at every stage, so the step leaves the straight line the filter cleared by a few
#: µm (measured −1.8e-5 m at rk4 h = 0.1 s without it); the claim is for the true discs.
STEP_MARGIN_M = 0.01


def _turns(dtype: torch.dtype, device: torch.device) -> Tensor:
    """The turns [rad] in order of preference: smaller first, starboard (positive) first."""
    n = round(180.0 / GRID_DEG)
    steps = [0.0]
    for i in range(1, n):
        steps += [i * GRID_DEG, -i * GRID_DEG]
    steps.append(180.0)
    return torch.tensor([math.radians(s) for s in steps], dtype=dtype, device=device)


def clear_margin(q: Tensor, v_rel: Tensor, radius: Tensor) -> Tensor:
    """min_{t ≥ 0} |q − v_rel t|² − R² (≥ 0: the straight-line motion stays out of the disc).

    Args:
        q: centre minus vehicle position (..., 2) [m].
        v_rel: vehicle velocity minus target velocity (..., 2) [m/s].
        radius: the disc's radius R (...) [m].
    """
    closing = dot(q, v_rel)
    speed2 = dot(v_rel, v_rel)
    cpa2 = dot(q, q) - torch.where(closing > 0, closing.square() / speed2.clamp(min=1e-18), 0.0)
    return cpa2 - radius.square()


def _worst_margin(
    cand: Tensor, p: Tensor, speed: Tensor, discs: Tensor, w: Tensor, moving: Tensor
) -> Tensor:
    """The worst :func:`clear_margin` over the moving targets of each candidate course:
    cand (R, C, 2) unit courses, p (R, 2), speed (R,), discs (R, K, 3), w (R, K, 2), moving
    (R, K) → (R, C)."""
    v_own = speed[:, None, None] * cand  # (R, C, 2)
    q = (discs[..., :2] - p.unsqueeze(-2)).unsqueeze(-3)  # (R, 1, K, 2)
    v_rel = v_own.unsqueeze(-2) - w.unsqueeze(-3)  # (R, C, K, 2)
    margin = clear_margin(q, v_rel, discs[..., 2].unsqueeze(-2) + STEP_MARGIN_M)  # (R, C, K)
    big = torch.finfo(cand.dtype).max
    return torch.where(moving.unsqueeze(-2), margin, big).amin(dim=-1)


def velocity_obstacle_filter(
    course: Tensor, p: Tensor, speed: Tensor, discs: Tensor, velocity: Tensor, moving: Tensor
) -> tuple[Tensor, Tensor]:
    """κ's course where it is clear of every moving target, else the nearest clear one.

    The grid is searched only for the states where κ's course is not clear.

    Args:
        course: the safeguard's unit course κ (..., S, 2).
        p: the vehicle's position (..., S, 2) [m].
        speed: its speed v (..., S) [m/s].
        discs: the targets' discs now, (north, east, radius) (..., S, K, 3) [m].
        velocity: their velocities (S, K, 2) [m/s].
        moving: (S, K) bool, the targets the filter acts on (a static disc is κ's alone).

    Returns:
        ``(course, feasible)``: the filtered unit course (..., S, 2) and whether it is clear of
        every moving target (..., S).
    """
    lead = course.shape[:-1]
    k = discs.shape[-2]
    flat = (
        course.reshape(-1, 2),
        p.expand(*lead, 2).reshape(-1, 2),
        speed.expand(lead).reshape(-1),
        discs.expand(*lead, k, 3).reshape(-1, k, 3),
        velocity.to(course.dtype).expand(*lead, k, 2).reshape(-1, k, 2),
        moving.expand(*lead, k).reshape(-1, k),
    )
    now = _worst_margin(flat[0].unsqueeze(-2), *flat[1:]).squeeze(-1) >= 0  # κ's course clear
    out, feasible = flat[0].clone(), now.clone()
    rows = (~now).nonzero().squeeze(-1)
    if len(rows):
        c, pp, v, d, w, m = (x[rows] for x in flat)
        turns = _turns(course.dtype, course.device)  # (C,)
        cand = rotate(unit(turns), c.unsqueeze(-2))  # (R, C, 2)
        worst = _worst_margin(cand, pp, v, d, w, m)  # (R, C)
        clear = worst >= 0
        ok = clear.any(dim=-1)
        pick = torch.where(ok, torch.argmax(clear.to(torch.int8), -1), torch.argmax(worst, -1))
        out[rows] = cand[torch.arange(len(rows), device=cand.device), pick]
        feasible[rows] = ok
    return out.reshape(course.shape), feasible.reshape(lead)
