"""Barrier function and the closed-form safeguarding law, eqs. (12)–(19) of the paper.

Obstacles are discs given as rows ``(north, east, radius)`` [m]. With several obstacles the
safeguard acts on the *most critical* one, the obstacle with the largest barrier value B. For
obstacles whose closures are disjoint this keeps Theorem 2: near the boundary of obstacle i its
barrier value is ≈ 0 while every other obstacle's is strictly negative, so obstacle i is the one
selected and the proof's identity Ḃᵢ = −v σ(Bᵢ) applies.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from safeguard_nn.geometry.plane import S, dot, safe_norm, safe_sqrt, sgn, where_chain

__all__ = [
    "UNROLL_OBSTACLES",
    "barrier",
    "boundary_offset",
    "critical_obstacle",
    "discrete_margin",
    "in_nominal_set",
    "moving_threshold",
    "obstacle_direction",
    "safeguard",
]

#: Most obstacles per scenario selected by a ``torch.where`` chain instead of ``argmax`` and
#: ``gather`` (:func:`critical_obstacle`).
UNROLL_OBSTACLES = 16


def barrier(p: Tensor, center: Tensor, radius: Tensor) -> Tensor:
    """Barrier B(p) = r − |p − p_o|, eq. (12) [m]: positive inside the obstacle."""
    return radius - safe_norm(p - center)


def obstacle_direction(p: Tensor, center: Tensor) -> Tensor:
    """Unit vector from the obstacle centre to the vehicle, z_o(p) = (p − p_o)/|p − p_o|, eq. (16).

    At p = p_o (outside the flow set C of eq. 18) the direction is undefined; there the function
    returns e₁ (North) with a zero gradient instead of NaN.
    """
    d = p - center
    n = safe_norm(d)
    ok = n > 0
    safe_n = torch.where(ok, n, torch.ones_like(n))
    e1 = torch.zeros_like(d)
    e1[..., 0] = 1.0
    return torch.where(ok.unsqueeze(-1), d / safe_n.unsqueeze(-1), e1)


def critical_obstacle(p: Tensor, obstacles: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Barrier value, direction z_o and index of the most critical obstacle.

    Args:
        p: NED position [m], shape (..., S, 2).
        obstacles: rows (north, east, radius) [m], shape (S, K, 3) or (..., S, K, 3).

    Returns:
        ``(B, z_o, index)`` with shapes (..., S), (..., S, 2), (..., S): the largest barrier value
        over the K obstacles, the direction from that obstacle's centre and its index (the
        first one on ties). Up to :data:`UNROLL_OBSTACLES` obstacles the selection is a chain
        of ``torch.where`` (vectorisable when compiled, docs/benchmarks.md step 19); above
        that, and in traces for TorchScript or ``torch.export`` (whose obstacle count stays a
        free dimension), ``argmax`` and ``gather``; same values either way.
    """
    centers = obstacles[..., :2]
    radii = obstacles[..., 2]
    n = obstacles.shape[-2]
    if n == 1:  # one obstacle: no selection (no indirect indexing when compiled)
        c1 = centers[..., 0, :]
        b = barrier(p, c1, radii[..., 0])
        return b, obstacle_direction(p, c1), torch.zeros(b.shape, dtype=torch.long, device=b.device)
    if where_chain(n, UNROLL_OBSTACLES):
        # a torch.where chain over the obstacles (first maximum on ties, as argmax): no
        # indirect indexing, so the compiled right-hand side vectorises across scenarios
        c = centers[..., 0, :]
        b = barrier(p, c, radii[..., 0])
        idx = torch.zeros(b.shape, dtype=torch.long, device=b.device)
        for j in range(1, n):
            cj = centers[..., j, :]
            bj = barrier(p, cj, radii[..., j])
            take = bj.detach() > b.detach()
            b = torch.where(take, bj, b)
            c = torch.where(take.unsqueeze(-1), cj, c)
            idx = torch.where(take, j, idx)
        return b, obstacle_direction(p, c), idx
    pk = p.unsqueeze(-2)
    b_all = barrier(pk, centers, radii)  # (..., S, K)
    idx = b_all.detach().argmax(dim=-1, keepdim=True)
    b = torch.gather(b_all, -1, idx).squeeze(-1)
    shape = b_all.shape
    c = torch.gather(centers.expand(*shape, 2), -2, idx.unsqueeze(-1).expand(*shape[:-1], 1, 2))
    z_o = obstacle_direction(p, c.squeeze(-2))
    return b, z_o, idx.squeeze(-1)


def safeguard(
    z: Tensor,
    zeta: Tensor,
    s: Tensor,
    side_tolerance: float = 0.0,
    side_reference: Tensor | None = None,
    side_override: Tensor | None = None,
) -> Tensor:
    """The safeguarding law κ(z, ζ, s), eq. (14).

    κ = z where zᵀζ ≥ s; otherwise κ = sζ + sgn(wᵀSζ)·√(1 − s²)·Sζ, the unit vector whose
    component along ζ is exactly s, on the same side of ζ as w: the paper takes w = z (the
    nominal course); ``side_reference`` takes the side from another direction, e.g. the
    vessel's own course over ground (docs/otter_safety.md).

    Args:
        z: nominal course, unit vectors (..., 2).
        zeta: obstacle direction z_o, unit vectors (..., 2).
        s: threshold σ(B) ∈ [−1, 1], shape (...).
        side_tolerance: offset δ of the side decision [-]: the side is +Sζ whenever
            zᵀSζ ≥ −δ (δ = 0 is the paper's sgn with sgn(0) = 1; δ < 0 a starboard band,
            :meth:`~safeguard_nn.guidance.law.GuidanceParameters.side_offset`). zᵀSζ is the
            sine of the angle between z and −ζ, so δ = 1e-4 treats courses within 0.006° of
            head-on as head-on. Either side satisfies ζᵀκ = s, so Theorem 2 holds for any δ; see
            docs/decisions.md for why the default closed loops use δ = 1e-4.
        side_reference: w (..., 2) of the side decision (only its direction matters); None is
            the paper's w = z. Either side satisfies ζᵀκ = s, so Theorem 2 holds for any w.
        side_override: (...) values in {−1, 0, +1}: where non-zero, the side of Sζ itself
            (−1 is a turn to starboard: :mod:`safeguard_nn.guidance.colreg`); 0 keeps the
            decision above. Either side satisfies ζᵀκ = s.

    Returns:
        The safeguarded course (..., 2), a unit vector.

    Value and gradient are finite on the whole domain: √(1 − s²) is evaluated with
    :func:`~safeguard_nn.geometry.plane.safe_sqrt` (finite slope at s = ±1) and sgn has zero
    gradient, so
    the branch that ``torch.where`` does not select never carries inf/NaN. At an exactly head-on
    course zᵀζ = −1 (outside Lemma 3's continuity set) zᵀSζ = 0 and sgn(0) = 1 picks the side +Sζ:
    for a vessel heading straight at the obstacle centre (z = −ζ) that is −Sz, i.e. it evades to
    port, deterministically.
    """
    s_zeta = S(zeta)
    w = z if side_reference is None else side_reference
    side = sgn(dot(w, s_zeta) + side_tolerance)
    if side_override is not None:
        side = torch.where(side_override != 0, side_override.to(side.dtype), side)
    root = safe_sqrt(1.0 - s * s)
    evasive = s.unsqueeze(-1) * zeta + (side * root).unsqueeze(-1) * s_zeta
    keep = dot(z, zeta) >= s
    return torch.where(keep.unsqueeze(-1), z, evasive)


def moving_threshold(
    sigma: Tensor, z_o: Tensor, velocity: Tensor, speed: Tensor, tracking_error_rad: float = 0.0
) -> tuple[Tensor, Tensor]:
    """The threshold s of κ for an obstacle moving at ``velocity``, and whether it is feasible.

    With the obstacle's centre moving at w, Ḃ = −z_oᵀ(ṗ − w) (docs/moving_obstacles.md). For a
    vehicle at speed U whose course χ̂ is within ē of κ, the boundary condition Ḃ ≤ 0 needs
    z_oᵀχ̂ ≥ q = z_oᵀw / U, which every course within ē of κ meets when
    z_oᵀκ ≥ s_req(q) = cos(arccos q − ē) = q cos ē + √(1 − q²) sin ē (q ≤ cos ē). So

        s = σ + s_req(q) − sin ē,     q = z_oᵀw / U (clamped to [−1, 1] when ē > 0),

    is σ + q for the unicycle (ē = 0: Ḃ = −U z_oᵀκ + z_oᵀw ≤ −U σ(B), Theorem 2's inequality),
    exactly σ for a static obstacle (q = 0), and s_req(q) on the boundary, where
    σ = tanh(c) = sin ē (:func:`boundary_offset`). The threshold is **feasible** where
    s ≤ 1 and q ≤ cos ē. Where s > 1 no course meets it and s is clamped to 1, i.e. κ = z_o:
    the course straight away from the obstacle, the fastest separation (the best effort). For
    ē > 0 and q > cos ē no course keeps Ḃ ≤ 0 on the boundary despite a tracking error ē:
    s_req is then 1, so that s = 1 (κ = z_o) on the boundary and s = σ + 1 − sin ē < 1 away from
    it, where the threshold does not bind; such states are flagged infeasible too. Either
    side of κ satisfies ζᵀκ = s.

    Args:
        sigma: σ(B, y) (...).
        z_o: unit direction from the obstacle's centre to the vehicle (..., 2).
        velocity: the obstacle's velocity w (..., 2) [m/s].
        speed: the vehicle's speed over ground U (...) [m/s]; floored at 1e-6 m/s.
        tracking_error_rad: the tracking error ē ∈ [0, π/2) absorbed on the boundary.

    Returns:
        ``(s, feasible)``: the threshold in [−1, 1] (...) and a bool (...).
    """
    q = dot(z_o, velocity) / speed.clamp(min=1e-6)
    if tracking_error_rad:
        q = q.clamp(-1.0, 1.0)
        c, s_e = math.cos(tracking_error_rad), math.sin(tracking_error_rad)
        lag = q * c + safe_sqrt(1.0 - q * q) * s_e
        required = torch.where(q <= c, lag, torch.ones_like(q))
        raw = sigma + (required - s_e)
        feasible = (q <= c) & (raw <= 1.0)
    else:
        raw = sigma + q
        feasible = raw <= 1.0
    return raw.clamp(-1.0, 1.0), feasible


def in_nominal_set(course: Tensor, z_o: Tensor, s: Tensor) -> Tensor:
    """Membership of the nominal set 𝒩, eq. (19): z_o(p)ᵀ κ̄(p, θ) ≥ σ(B(p)); bool (...)."""
    return dot(z_o, course) >= s


def boundary_offset(tracking_error_rad: float) -> float:
    """Offset c = atanh(sin ē) of σ's argument that makes σ = sin ē on the true boundary.

    The Otter's safeguard evaluates σ = tanh(B / a + c) (a = a or a_φ(B, y),
    :meth:`~safeguard_nn.saturation.laws.Saturation.forward`), so at B = 0 σ = tanh(c) = sin ē
    for *any* a > 0, i.e. for any network weights. Then z_oᵀκ ≥ sin ē there, and a course over
    ground within ē of κ has z_oᵀχ̂ ≥ cos(arccos(sin ē) + ē) = 0, so Ḃ = −U z_oᵀχ̂ ≤ 0 on the
    boundary (docs/otter_safety.md, Proposition 1). ē = 0 gives c = 0, the paper's σ.

    Args:
        tracking_error_rad: the course-tracking error ē ∈ [0, π/2) [rad] to absorb.
    """
    if not 0.0 <= tracking_error_rad < math.pi / 2:
        raise ValueError(f"tracking error must be in [0, pi/2) rad, got {tracking_error_rad}")
    return math.atanh(math.sin(tracking_error_rad))


def discrete_margin(step_s: float, speed: Tensor, radius: Tensor, slope_bound: Tensor) -> Tensor:
    """The guidance margin m [m] that keeps the unicycle's rk4 steps out of the true disc.

    m = 4hU + ā·atanh(3hU/r) for step h [s], speed U [m/s], radius r [m] and ā ≥ every slope
    parameter σ can use (a bound on a or a_φ, :meth:`~safeguard_nn.saturation.laws.Saturation.
    slope_bound`). The rk4 is torchdiffeq's (and the fused engine's) 3/8 rule, whose stage points
    lie up to 3hU from the step's start (p + hk₁/3, p + h(k₂ − k₁/3), p + h(k₁ − k₂ + k₃), times
    U) and whose weights (1, 3, 3, 1)/8 are positive. With the safeguard applied to the disc of
    radius r + m, every rk4 step from a point outside the true disc ends outside it, for any
    weights (docs/safety.md, "The guarantee in discrete time"): within hU of the true boundary
    every stage point lies in the margin band at depth > m − 4hU, so σ > tanh((m − 4hU)/ā) =
    3hU/r there, which leaves each stage's course at less than a right angle from z_o of the
    step's start. Needs 3hU < r: a disc with 3hU ≥ r gets no margin (no margin can give the
    guarantee there; the continuous-time law acts on it). Shapes broadcast: speed (S, 1),
    radius (S, K) → (S, K).
    """
    ratio = 3.0 * step_s * speed / radius
    covered = ratio < 1.0
    ratio = torch.where(covered, ratio, torch.zeros_like(ratio))  # no inf (nor its gradient)
    margin = 4.0 * step_s * speed + slope_bound * torch.atanh(ratio)
    return torch.where(covered, margin, torch.zeros_like(margin))
