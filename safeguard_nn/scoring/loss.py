"""The training loss (25)–(28) of the paper, plus an optional penetration penalty.

Units: ε₂ in metres; the turn rate ω is compared with c₃ in the unit ``turn_rate_unit``
("rad_s" or "deg_s"), i.e. ω is converted to that unit before (27) is evaluated, so c₂ has the
unit 1/(turn-rate unit)² and c₁ the unit 1/m².

Beyond the paper: ``c_entry`` [1/m²] adds c_entry·Σ_k max(0, −clearance_k)², the squared depth
by which the vehicle is *inside* an obstacle (true radius). The paper's loss never penalises
entering; for the unicycle entering is impossible (Theorem 2), but the Otter's autopilot lags the
commanded course, and without this term gradient descent lowers (26) by evading later and
cutting into the obstacle. ``c_entry = 0`` gives the paper's loss exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import torch
from torch import Tensor

from safeguard_nn.geometry.obstacles import clearance
from safeguard_nn.geometry.plane import angle
from safeguard_nn.scoring.encounter import (
    EncounterBreakdown,
    EncounterWeights,
    encounter_objective,
    penetration_cost,
)
from safeguard_nn.sim.setup import SimulationSetup
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.vehicles.trajectory import Trajectory

__all__ = ["LossBreakdown", "LossWeights", "closed_loop_loss", "evaluate_loss", "sample_terms"]

_TURN_RATE_SCALE = {"rad_s": 1.0, "deg_s": 180.0 / math.pi}


@dataclass(frozen=True)
class LossWeights:
    """Weights of the loss (25)–(27).

    Attributes:
        c1: weight of the squared cross-track error while evading (eq. 26) [1/m²].
        c2: weight of the squared turn-rate excess while evading (eq. 27).
        c3: turn-rate threshold of (27), in ``turn_rate_unit``.
        turn_rate_unit: "deg_s" or "rad_s": the unit in which ω is compared with c3.
        c_entry: weight of the squared penetration depth into obstacles [1/m²] (0: paper).
        objective: the whole-encounter objective's weights, which :func:`evaluate_loss`
            then minimises instead of (25)–(28) (``loss.kind=encounter``); None: the paper's
            loss. :func:`closed_loop_loss` is always the paper's.
    """

    c1: float = 1.0
    c2: float = 1000.0
    c3: float = 100.0
    turn_rate_unit: str = "rad_s"
    c_entry: float = 0.0
    objective: EncounterWeights | None = None

    def __post_init__(self) -> None:
        if self.turn_rate_unit not in _TURN_RATE_SCALE:
            raise ValueError(
                f"loss.turn_rate_unit must be one of {sorted(_TURN_RATE_SCALE)}, "
                f"got {self.turn_rate_unit!r}"
            )
        for name in ("c1", "c2", "c3", "c_entry"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"loss.{name} must be finite and >= 0, got {value}")


@dataclass(frozen=True)
class LossBreakdown:
    """The loss and its parts; per-scenario tensors have shape (S,).

    Attributes:
        total: 𝓛(φ) of eq. (28), the sum over scenarios (scalar).
        cross_track: Σ_k l₁ per scenario (eq. 26).
        turn_rate: Σ_k l₂ per scenario (eq. 27).
        entry: c_entry·Σ_k (penetration depth)² per scenario (0 without obstacles/weight).
        per_scenario: L(x̄) of eq. (25) (+ the entry term) per scenario.
        penalised_fraction: fraction of all samples k ≥ 1 with an active turn-rate penalty.
        evasive_fraction: fraction of all samples k ≥ 1 outside 𝒩.
        encounter: with :attr:`LossWeights.objective`, the whole-encounter objective, whose
            ``total`` is then :attr:`total` (what training minimises); else None.
        paper_total: the paper's loss (28) (the same as :attr:`total` without an objective).
    """

    total: Tensor
    cross_track: Tensor
    turn_rate: Tensor
    entry: Tensor
    per_scenario: Tensor
    penalised_fraction: Tensor
    evasive_fraction: Tensor
    encounter: EncounterBreakdown | None = None
    paper_total: Tensor | None = None


def sample_terms(traj: Trajectory, weights: LossWeights) -> tuple[Tensor, Tensor, Tensor]:
    """The terms of (26)–(27) at every sample k = 1 … N−1, before the gating by 𝒩: c₁ε₂²,
    c₂·max(0, |ω| − c₃)² and |ω| in ``turn_rate_unit``, each of shape (N−1, S).
    :func:`closed_loop_loss` keeps them where the vehicle is outside 𝒩 (and |ω| ≥ c₃)."""
    eps2 = traj.eps[1:, :, 1]
    omega = traj.turn_rate[1:].abs() * _TURN_RATE_SCALE[weights.turn_rate_unit]
    excess = torch.clamp(omega - weights.c3, min=0.0)
    return weights.c1 * eps2 * eps2, weights.c2 * excess * excess, omega


def closed_loop_loss(
    traj: Trajectory,
    weights: LossWeights,
    obstacles: Tensor | None = None,
    obstacle_velocity: Tensor | None = None,
) -> LossBreakdown:
    """Evaluate (25)–(28) on a batch of trajectories (samples k = 1 … N−1, as in eq. 25).

    Where the vehicle is outside the nominal set 𝒩 (eq. 19) it pays c₁ε₂² and, if
    |ω| ≥ c₃, c₂(|ω| − c₃)²; inside 𝒩 it pays nothing. With ``obstacles`` (S, K, 3) (true
    radii) and ``weights.c_entry > 0`` every sample inside an obstacle also pays
    c_entry·depth²; ``obstacle_velocity`` (S, K, 2) moves the discs (centre + t·velocity).
    """
    evasive = ~traj.nominal[1:]
    cross_term, turn_term, omega = sample_terms(traj, weights)
    zero = torch.zeros_like(cross_term)
    l1 = torch.where(evasive, cross_term, zero)
    penalised = evasive & (omega >= weights.c3)
    l2 = torch.where(penalised, turn_term, zero)
    cross = l1.sum(dim=0)
    turn = l2.sum(dim=0)
    entry = torch.zeros_like(cross)
    if obstacles is not None and weights.c_entry > 0:
        w = None if obstacle_velocity is None else obstacle_velocity.to(traj.p.dtype)
        c = clearance(traj.p[1:], obstacles.to(traj.p.dtype), w, traj.t[1:])
        entry = penetration_cost(c, weights.c_entry)
    per = cross + turn + entry
    n = max(evasive.numel(), 1)
    total = per.sum()
    return LossBreakdown(
        total=total,
        cross_track=cross,
        turn_rate=turn,
        entry=entry,
        per_scenario=per,
        penalised_fraction=penalised.sum() / n,
        evasive_fraction=evasive.sum() / n,
        paper_total=total,
    )


def evaluate_loss(setup: SimulationSetup, weights: LossWeights) -> tuple[Trajectory, LossBreakdown]:
    """Simulate and evaluate the loss (28) (with gradients if the saturation has parameters);
    with :attr:`LossWeights.objective` the whole-encounter objective is the ``total``.

    The loss differentiates only ε, ω and p (and reads the membership of 𝒩), so the
    trajectory is assembled with ``constant_guidance=True``: with the fused integrator the
    Otter's guidance outputs (course command, σ, B, u₆, ...) carry no gradient (the unicycle's
    course and turn rate are guidance outputs, so it re-evaluates them). For a loss of your
    own on those fields use :func:`run_setup`.
    """
    traj = run_setup(setup, constant_guidance=True)
    sc = setup.scenarios
    lb = closed_loop_loss(traj, weights, sc.obstacles, sc.velocity_if_moving)
    if weights.objective is None:
        return traj, lb
    _, tangent = sc.path.to(traj.p.dtype).evaluate(traj.theta)
    eb = encounter_objective(
        traj.t,
        traj.p,
        traj.eps[..., 1],
        traj.turn_rate,
        traj.course,
        angle(tangent),
        sc.obstacles,
        weights.objective,
        sc.velocity_if_moving,
    )
    return traj, replace(lb, total=eb.total, encounter=eb, paper_total=lb.total)
