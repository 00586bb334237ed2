"""SB-MPC as a sampled-data controller on the package's own closed loops (``guidance=sbmpc``).

Every ``decision_period_s`` the controller simulates each control behaviour of
:func:`~safeguard_nn.guidance.sbmpc.behaviours` from the current state over the horizon — on
the *same* closed loop that is being simulated (the Otter's 6-DOF model with its autopilot and
actuators, or the unicycle), all behaviours of all scenarios in one batch, with fixed-step rk4
at ``prediction_step_s`` — and predicts the targets at their constant velocities. It scores
them with :func:`~safeguard_nn.guidance.sbmpc.behaviour_cost` and holds the cheapest
behaviour until the next decision: the closed loop's held states (χ_ca, u₁ or v) are set and
the loop is integrated over the period with the setup's own solver. The controller has exact
target states (no sensor model), like every other guidance variant of the package.

Ties (costs within :data:`TIE_TOLERANCE`, relative) go to the behaviour listed first: full
speed before slowing down, the smaller offset before the larger, starboard before port
(COLREG Rules 14(c) and 17(c): in doubt, turn to starboard), so a symmetric encounter does not
depend on round-off.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from safeguard_nn.geometry.obstacles import discs_at
from safeguard_nn.geometry.plane import angle, safe_norm
from safeguard_nn.guidance.colreg import classify
from safeguard_nn.guidance.sbmpc import SbMpcParameters, behaviour_cost, behaviours
from safeguard_nn.vehicles.closed_loop import BehaviourLoop
from safeguard_nn.vehicles.trajectory import Trajectory

__all__ = ["TIE_TOLERANCE", "Decision", "behaviour_states", "decide", "run_sbmpc"]

log = logging.getLogger(__name__)

#: Relative cost difference below which two behaviours tie (the earlier listed one is taken).
TIE_TOLERANCE = 1e-9

Integrator = Callable[..., Tensor]


@dataclass(frozen=True)
class Decision:
    """One decision for S scenarios: the chosen course offset [rad], speed factor and held
    second entry (Otter: surge force [N]; unicycle: speed [m/s]), each (S,), and its cost."""

    offset: Tensor
    factor: Tensor
    held: Tensor
    cost: Tensor


def _held_slice(loop: BehaviourLoop) -> slice:
    held = loop.held
    if held is None or loop.behaviour_table is None:
        raise ValueError("SB-MPC needs a closed loop built with a behaviour table")
    return held


def behaviour_states(
    loop: BehaviourLoop, params: SbMpcParameters, x: Tensor
) -> tuple[Tensor, Tensor, Tensor]:
    """States x (S, n_x) once per behaviour of :func:`~safeguard_nn.guidance.sbmpc.behaviours`,
    each holding its behaviour: (n_b, S, n_x), with the behaviours' offsets [rad] and speed
    factor indices (n_b,)."""
    held = _held_slice(loop)
    assert loop.behaviour_table is not None
    offsets, index = behaviours(params)
    offsets, index = offsets.to(x), index.to(x.device)
    xb = x.unsqueeze(0).repeat(len(offsets), *([1] * x.dim()))  # (n_b, S, n_x)
    xb[..., held.start] = offsets[:, None]
    xb[..., held.start + 1] = loop.behaviour_table.to(x)[:, index].T
    return xb, offsets, index


@torch.no_grad()
def decide(
    loop: BehaviourLoop,
    params: SbMpcParameters,
    x: Tensor,
    t: float,
    last_offset: Tensor,
    last_factor: Tensor,
    integrate: Integrator,
) -> Decision:
    """The behaviour SB-MPC chooses at states x (S, n_x) and time t [s] (module docstring);
    no gradient (the choice is an argmin)."""
    x = x.detach()
    _held_slice(loop)
    assert loop.behaviour_table is not None
    table = loop.behaviour_table.to(x)  # (S, n_P)
    obstacles = loop.obstacles
    if obstacles is None:  # nothing to avoid: the nominal behaviour, no prediction
        zero = torch.zeros_like(x[..., 0])
        return Decision(zero, torch.ones_like(zero), table[:, 0], zero)
    xb, offsets, index = behaviour_states(loop, params, x)
    factors = torch.tensor(params.speed_factors, dtype=x.dtype, device=x.device)[index]
    n, h = params.prediction_samples, params.prediction_step_s
    tau = torch.arange(n + 1, dtype=x.dtype, device=x.device) * h
    xs = integrate(loop, xb, t + tau, method="rk4", options={"step_size": h})
    p, v = loop.position_velocity(xs[1:])
    p0, v0 = loop.position_velocity(x)
    obstacles = obstacles.to(x)
    w = loop.obstacle_velocity
    w = torch.zeros_like(obstacles[..., :2]) if w is None else w.to(x)
    now = discs_at(obstacles, w, torch.tensor(t, dtype=x.dtype, device=x.device))
    situation = classify(p0, angle(v0), safe_norm(v0), now, w)
    discs = discs_at(obstacles, w, t + tau[1:])
    cost = behaviour_cost(
        params, tau[1:], p, v, discs, w, situation, offsets, factors, last_offset, last_factor
    )
    best = cost.min(dim=0).values
    ties = cost <= best + TIE_TOLERANCE * (1.0 + best.abs())
    pick = torch.argmax(ties.to(torch.int8), dim=0)  # the first behaviour listed among the ties
    rows = torch.arange(x.shape[-2], device=x.device)
    return Decision(offsets[pick], factors[pick], table[rows, index[pick]], best)


def run_sbmpc(
    system: BehaviourLoop,
    params: SbMpcParameters,
    x0: Tensor,
    t: Tensor,
    integrate: Integrator,
    solver: dict[str, Any],
) -> Trajectory:
    """Simulate the closed loop under SB-MPC from x0 (S, n_x) and return its trajectory at t.

    Decisions at t₀, t₀ + period, … < t_end; between two of them the loop is integrated with
    ``integrate(system, x, times, **solver)`` (the setup's method, options and tolerances)
    with the behaviour held in its state.
    """
    held = _held_slice(system)
    period = params.decision_period_s
    t0, t_end = float(t[0]), float(t[-1])
    count = max(1, int((t_end - t0) / period - 1e-9) + 1)
    decisions = t0 + period * torch.arange(count, dtype=t.dtype, device=t.device)
    times = torch.unique(torch.cat((t, decisions)))
    x = x0.clone()
    last_offset = torch.zeros_like(x0[..., 0])
    last_factor = torch.ones_like(last_offset)
    states: list[Tensor] = []
    for k in range(count):
        start = float(decisions[k])
        end = float(decisions[k + 1]) if k + 1 < count else t_end
        d = decide(system, params, x, start, last_offset, last_factor, integrate)
        x = x.clone()
        x[..., held.start], x[..., held.start + 1] = d.offset, d.held
        last_offset, last_factor = d.offset, d.factor
        segment = times[(times >= start) & (times <= end)]  # start and end are both in times
        xs = integrate(system, x, segment, **solver)
        states.append(xs[:-1])
        x = xs[-1]
    states.append(x.unsqueeze(0))
    every = torch.cat(states)
    if every.shape[0] != len(times):
        raise RuntimeError(f"SB-MPC: {every.shape[0]} states for {len(times)} times")
    log.debug("SB-MPC: %d decisions, %d behaviours each", count, len(behaviours(params)[0]))
    return system.trajectory(t, every[torch.searchsorted(times, t)])
