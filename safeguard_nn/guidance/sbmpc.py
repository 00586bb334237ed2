"""Simulation-based MPC (SB-MPC): the control behaviours and their cost (Johansen, Perez &
Cristofaro, "Ship collision avoidance and COLREGS compliance using simulation-based control
behavior selection with predictive hazard assessment", IEEE T-ITS 17(12), 2016).

A *control behaviour* b = (χ_ca, P) is a course offset χ_ca [rad] added to the nominal LOS
course and a speed factor P ∈ [0, 1] on the nominal speed, both held over the prediction
horizon. Every behaviour of a finite set is simulated over the horizon (by the caller:
:mod:`safeguard_nn.sim.sbmpc`, on the vessel's own closed loop) and scored here, per scenario,
by the paper's cost

    H(b) = max_k max_τ [ C_k(τ) R_k(τ) + κ μ_k(τ) ] + f(P, χ_ca) + g(P, χ_ca),

    R_k(τ) = τ^(−p) (d_safe / d_k(τ))^q     if d_k(τ) ≤ d_safe, else 0     (collision risk)
    C_k(τ) = K_coll |v(τ) − w_k|²                                           (collision cost)
    μ_k(τ) = 1 if target k is a head-on or a give-way crossing (Rules 14–15) at the decision,
             is within d_close and lies on own ship's starboard side at τ (the passage the
             rules forbid: starboard to starboard, or crossing ahead of it), else 0
    f      = k_P (1 − P) + k_χ χ_ca²                             (deviation)
    g      = k_ΔP |P − P_last| + k_Δχ± (χ_ca − χ_ca,last)²       (change; port costs more)

with d_k = |p − c_k| − r_k the clearance between own ship and target k's disc (the paper's
ships are points with a safety distance; here the discs are the targets' domains, so the risk
grows without bound at the disc's edge as the paper's does at a point ship), d_safe and d_close
the safe and close margins, τ ∈ (0, T] the prediction times after the decision (the clearance
is clamped at :data:`MIN_CLEARANCE_M` inside a disc), v own ship's predicted velocity over ground
and w_k the target's constant velocity. The situation of each target is the package's one
COLREG classification (:func:`safeguard_nn.guidance.colreg.classify`) at the decision time,
rather than per-sample angle tests. Angles: from North towards East, so a positive offset turns
to starboard. docs/sbmpc.md gives the parameters' sources and scaling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import torch
from torch import Tensor

from safeguard_nn.geometry.plane import S, dot, rotate, safe_norm, unit
from safeguard_nn.guidance.colreg import CROSSING_GIVE_WAY, HEAD_ON
from safeguard_nn.guidance.law import SafeGuidance

__all__ = ["MIN_CLEARANCE_M", "SbMpcParameters", "behaviour_cost", "behaviours", "held_guidance"]

#: Clearance [m] at which the collision risk stops growing (a predicted entry).
MIN_CLEARANCE_M = 1e-3


@dataclass(frozen=True)
class SbMpcParameters:
    """Tuning of SB-MPC (SI units; docs/sbmpc.md has the defaults' sources).

    Attributes:
        course_offsets_rad: the course offsets χ_ca [rad] (positive: starboard).
        speed_factors: the speed factors P ∈ [0, 1] on the nominal speed.
        decision_period_s: time between decisions [s]; the chosen behaviour is held meanwhile.
        horizon_s: prediction horizon T [s].
        prediction_step_s: rk4 step of the prediction [s]; the cost samples every step.
        safe_margin_m: d_safe [m]: the clearance below which the collision risk acts.
        close_margin_m: d_close [m]: the clearance below which the COLREG penalty applies.
        exponent_p: p of R (weight of the time to the event), ≥ 1/2.
        exponent_q: q of R (weight of the distance inside d_safe), ≥ 1.
        k_coll: K_coll of C [s²/m²].
        kappa: κ, the COLREG penalty.
        k_p: k_P, the cost of slowing down.
        k_chi: k_χ [1/rad²], the cost of a course offset.
        k_dp: k_ΔP, the cost of a change of speed factor.
        k_dchi_starboard: k_Δχ [1/rad²] of a change to starboard.
        k_dchi_port: k_Δχ [1/rad²] of a change to port.
    """

    course_offsets_rad: tuple[float, ...] = tuple(math.radians(15.0 * i) for i in range(-6, 7))
    speed_factors: tuple[float, ...] = (1.0, 0.5, 0.0)
    decision_period_s: float = 2.0
    horizon_s: float = 30.0
    prediction_step_s: float = 0.1
    safe_margin_m: float = 3.0
    close_margin_m: float = 15.0
    exponent_p: float = 1.0
    exponent_q: float = 4.0
    k_coll: float = 0.5
    kappa: float = 3.0
    k_p: float = 2.5
    k_chi: float = 1.3
    k_dp: float = 2.0
    k_dchi_starboard: float = 0.9
    k_dchi_port: float = 1.2

    def __post_init__(self) -> None:
        if not self.course_offsets_rad or not self.speed_factors:
            raise ValueError("SB-MPC needs at least one course offset and one speed factor")
        if any(not 0.0 <= p <= 1.0 for p in self.speed_factors):
            raise ValueError(f"speed factors must be in [0, 1], got {self.speed_factors}")
        if any(abs(c) >= math.pi for c in self.course_offsets_rad):
            raise ValueError("course offsets must be in (-180, 180) deg")
        for name in ("decision_period_s", "horizon_s", "prediction_step_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SB-MPC {name} must be > 0, got {getattr(self, name)}")
        if self.prediction_step_s > self.horizon_s:
            raise ValueError("SB-MPC prediction_step_s must not exceed horizon_s")
        if not self.exponent_p >= 0.5 or not self.exponent_q >= 1.0:
            raise ValueError("SB-MPC needs exponent_p >= 1/2 and exponent_q >= 1")
        if not 0 < self.safe_margin_m <= self.close_margin_m:
            raise ValueError("SB-MPC needs 0 < safe_margin_m <= close_margin_m")

    @property
    def prediction_samples(self) -> int:
        """Prediction steps n over the horizon (the last one ends at or after T)."""
        return max(1, math.ceil(self.horizon_s / self.prediction_step_s - 1e-9))


def behaviours(params: SbMpcParameters) -> tuple[Tensor, Tensor]:
    """Every behaviour's (course offset [rad], index of its speed factor), each (n_b,), in the
    order of preference that breaks ties (:mod:`safeguard_nn.sim.sbmpc`): faster speed factors
    first, then smaller offsets, starboard before port."""
    order = sorted(params.course_offsets_rad, key=lambda c: (abs(c), c < 0))
    speeds = sorted(range(len(params.speed_factors)), key=lambda i: -params.speed_factors[i])
    offsets = torch.tensor(order, dtype=torch.float64)
    index = torch.tensor(speeds).repeat_interleave(len(order))
    return offsets.repeat(len(speeds)), index


def held_guidance(g: SafeGuidance, offset: Tensor) -> SafeGuidance:
    """The guidance under a held behaviour: the nominal LOS course κ̄ turned by χ_ca (...)
    [rad] (positive: to starboard) instead of κ's; nominal where χ_ca = 0, and no κ threshold
    to miss (feasible everywhere). B and z_o stay the most critical disc's (the record)."""
    course = rotate(unit(offset.to(g.nominal.course.dtype)), g.nominal.course)
    feasible = torch.ones_like(g.feasible)
    return replace(g, course=course, nominal_active=offset == 0, feasible=feasible)


def behaviour_cost(
    params: SbMpcParameters,
    tau: Tensor,
    position: Tensor,
    velocity: Tensor,
    discs: Tensor,
    target_velocity: Tensor,
    situation: Tensor,
    offset: Tensor,
    factor: Tensor,
    last_offset: Tensor,
    last_factor: Tensor,
) -> Tensor:
    """H(b) of the module docstring for every behaviour and scenario, shape (n_b, S).

    Args:
        params: the tuning (margins, exponents, weights).
        tau: prediction times after the decision τ > 0 [s], (n,).
        position: own ship's predicted NED positions [m], (n, n_b, S, 2).
        velocity: its predicted NED velocities over ground [m/s], (n, n_b, S, 2).
        discs: the targets' predicted discs (north, east, radius) [m], (n, S, K, 3).
        target_velocity: their constant NED velocities [m/s], (S, K, 2).
        situation: their COLREG situations at the decision (S, K)
            (:func:`~safeguard_nn.guidance.colreg.classify`).
        offset: each behaviour's course offset [rad], (n_b,).
        factor: each behaviour's speed factor, (n_b,).
        last_offset, last_factor: the behaviour chosen at the previous decision, (S,) each.
    """
    dt = position.dtype
    rel = discs[:, None, :, :, :2] - position.unsqueeze(-2)  # own ship -> target, (n, b, S, K, 2)
    clear = safe_norm(rel) - discs[:, None, :, :, 2]
    d_safe = params.safe_margin_m
    t = tau.to(dt)[:, None, None, None]
    ratio = d_safe / clear.clamp(min=MIN_CLEARANCE_M)
    risk = torch.where(
        clear <= d_safe, t.pow(-params.exponent_p) * ratio.pow(params.exponent_q), 0.0
    )
    closing = velocity.unsqueeze(-2) - target_velocity.to(dt)
    cost = params.k_coll * dot(closing, closing)
    heading = velocity / safe_norm(velocity).clamp(min=1e-9).unsqueeze(-1)
    starboard = dot(rel, S(heading).unsqueeze(-2)) > 0
    ruled = (situation == HEAD_ON) | (situation == CROSSING_GIVE_WAY)
    close = clear <= params.close_margin_m
    mu = (ruled & close & starboard).to(dt)
    hazard = (cost * risk + params.kappa * mu).amax(dim=(0, -1))  # (b, S)
    off, fac = offset.to(dt)[:, None], factor.to(dt)[:, None]
    change = off - last_offset.to(dt)
    k_dchi = torch.where(change >= 0, params.k_dchi_starboard, params.k_dchi_port)
    deviation = params.k_p * (1.0 - fac) + params.k_chi * off.square()
    switching = params.k_dp * (fac - last_factor.to(dt)).abs() + k_dchi * change.square()
    # a prediction that diverged (non-finite states) must never be chosen
    return torch.nan_to_num(hazard + deviation + switching, nan=math.inf)
