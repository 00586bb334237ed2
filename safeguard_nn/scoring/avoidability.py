"""Avoidability oracle: can *any* admissible course manoeuvre of the Otter avoid the obstacles?

An encounter is **avoidable** when one manoeuvre of a small family keeps the 6-DOF Otter outside
every obstacle (:func:`~safeguard_nn.geometry.obstacles.entered` is false) over the horizon.
The manoeuvres are those the course guidance could ask for: the encounter's constant surge force
u₁ and a yaw moment |u₆| ≤ u₆_max (the autopilot's limit,
:func:`~safeguard_nn.vehicles.otter.autopilot.max_yaw_moment`); the speed is not a control of
this guidance, so braking is not admissible. The demands reach the hull through the configured
actuators (``actuators``: generalised forces, or the propellers with their allocation and shaft
lag, :mod:`safeguard_nn.vehicles.otter.actuators`). For each side (port, starboard):

1. **loiter**: u₆ = ±u₆_max from t = 0 for the whole horizon (the tightest turn the vessel can
   make; without current it circles for ever, so it is a witness for all time);
2. **turn then hold**: u₆ = ±u₆_max for T₁ ∈ ``turn_s``, then the course autopilot holds the
   course over ground reached at T₁ (straight ahead for T₁ = 0).

The family is tried in that order, each stage only on the encounters still undecided. A witness
proves avoidability; its absence means *no manoeuvre of the family* avoids, which is exact for
the extreme cases (the fastest turn to either side enters a large obstacle straight ahead:
tests/test_avoidability.py) and otherwise a conservative verdict: metrics and the safety report
list those encounters as unavoidable, never drop them. docs/otter_safety.md. Moving obstacles
(``obstacle_velocity``) are checked at their positions at each time (docs/moving_obstacles.md);
the family has no braking and no waiting, so against a fast pursuer it is conservative too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn
from torchdiffeq import odeint

from safeguard_nn.geometry.obstacles import clearance, entered
from safeguard_nn.geometry.plane import safe_norm
from safeguard_nn.scenarios.currents import start_in_current
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.vehicles.otter.actuators import Actuators, GeneralizedForces
from safeguard_nn.vehicles.otter.autopilot import CourseAutopilot
from safeguard_nn.vehicles.otter.equilibrium import steady_state
from safeguard_nn.vehicles.otter.model import Otter, OtterState

__all__ = ["TURN_S", "Avoidability", "avoidability"]

#: Default turn durations T₁ [s] of the turn-then-hold manoeuvres (0: straight ahead).
TURN_S = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0)


@dataclass(frozen=True)
class Avoidability:
    """Verdict of :func:`avoidability` per encounter.

    Attributes:
        avoidable: (S,) bool, a manoeuvre of the family avoids every obstacle.
        clearance_m: (S,) minimum clearance [m] of the best manoeuvre among the stages tried:
            an encounter leaves the search at the first stage with a witness, so this is a
            witness's clearance, not the best possible one; where none avoids, the largest over
            the whole family.
        witness: one label per encounter, e.g. ``"loiter port"``, ``"turn starboard 2 s, hold"``,
            or ``""`` when none avoids.
    """

    avoidable: Tensor
    clearance_m: Tensor
    witness: tuple[str, ...]

    @property
    def unavoidable_indices(self) -> list[int]:
        """Indices of the encounters without a witness."""
        return [int(i) for i in torch.nonzero(~self.avoidable).flatten()]


class _Manoeuvre(nn.Module):
    """Otter + actuator states + integral under the demand u₆ = side·u₆_max (turn) or the
    autopilot holding z_d; the demands reach the hull through the actuators."""

    def __init__(
        self,
        plant: tuple[Otter, Actuators],
        autopilot: CourseAutopilot,
        surge_force: Tensor,
        current: Tensor | None,
        side: Tensor | None = None,
        hold: Tensor | None = None,
    ) -> None:
        super().__init__()
        (self.otter, self.actuators), self.autopilot = plant, autopilot
        self.surge_force, self.current = surge_force, current
        self.side, self.hold = side, hold

    def forward(self, t: Tensor, x: Tensor) -> Tensor:
        xo = x[..., : OtterState.SIZE]
        act = x[..., OtterState.SIZE : -1]
        if self.hold is None:
            assert self.side is not None
            u6 = self.side * self.autopilot.u6_max
            integral_dot = torch.zeros_like(u6)
        else:
            u6, integral_dot = self.autopilot.yaw_moment(self.hold, xo, x[..., -1], self.current)
        tau, act_dot = self.actuators.force(act, self.surge_force, u6)
        xo_dot = self.otter.rates(xo, tau, self.current)
        return torch.cat((xo_dot, act_dot, integral_dot.unsqueeze(-1)), dim=-1)


def _run(system: nn.Module, x0: Tensor, duration: float, step_s: float) -> tuple[Tensor, Tensor]:
    """Times (N,) and states (N, M, 14 + n_a) on the step grid of [0, duration] (at least the
    two ends)."""
    n = max(1, math.ceil(duration / step_s - 1e-9))
    t = torch.linspace(0.0, n * step_s, n + 1, dtype=x0.dtype)
    with torch.no_grad():
        return t, odeint(system, x0, t, method="rk4", options={"step_size": step_s})


def _clearance(t: Tensor, xs: Tensor, obstacles: Tensor, velocity: Tensor | None, m: int) -> Tensor:
    """Minimum over time of the clearance (M·S,) of states xs (N, M·S, n) at times t (N,) [s]
    to the obstacles tiled m times (moving ones at their positions at t)."""
    w = None if velocity is None else _tile(velocity, m)
    return clearance(xs[..., OtterState.NE], _tile(obstacles, m), w, t).min(dim=0).values


def _tile(x: Tensor, m: int) -> Tensor:
    return x.repeat((m,) + (1,) * (x.dim() - 1))


#: The sides of the loiter and turn manoeuvres (−1: port, +1: starboard) and their names.
_SIDES = (-1.0, 1.0)
_SIDE_NAMES = {-1.0: "port", 1.0: "starboard"}


def avoidability(
    otter: Otter,
    autopilot: CourseAutopilot,
    scenarios: ScenarioSet,
    horizon_s: float,
    step_s: float = 0.1,
    turn_s: Sequence[float] = TURN_S,
    actuators: Actuators | None = None,
) -> Avoidability:
    """Decide for each encounter whether a manoeuvre of the family avoids every obstacle.

    Args:
        otter: the plant (its dtype is used).
        autopilot: the course autopilot (its u₆_max bounds the yaw moment; it holds the course).
        scenarios: S encounters (start, heading, surge force, current, obstacles).
        horizon_s: the horizon over which the witness must stay outside [s].
        step_s: rk4 step [s].
        turn_s: turn durations T₁ of the turn-then-hold manoeuvres [s].
        actuators: how the demands reach the hull (default: generalised forces); with
            propellers the turns are limited by the allocation and the shaft dynamics.
    """
    sc = scenarios.to(otter.dtype)
    s = len(sc)
    cur = sc.current if bool((sc.current != 0).any()) else None
    act = actuators if actuators is not None else GeneralizedForces()
    plant = (otter, act)
    x0 = _initial_state(otter, act, sc, cur)
    best = torch.full((s,), -math.inf, dtype=x0.dtype)
    witness = [""] * s

    def offer(idx: Tensor, c: Tensor, labels: list[str]) -> None:
        """c (M, len(idx)): candidates' clearances; keep each encounter's best."""
        k = c.argmax(dim=0)
        top = c.max(dim=0).values
        for j, i in enumerate(idx.tolist()):
            if bool(top[j] > best[i]):
                best[i] = top[j]
                witness[i] = labels[int(k[j])] if not bool(entered(top[j])) else ""

    def undecided() -> Tensor:
        return torch.nonzero(entered(best)).flatten()

    # stage 1: loiter to either side
    m = len(_SIDES)
    side = torch.tensor(_SIDES, dtype=x0.dtype).repeat_interleave(s)
    loop = _Manoeuvre(
        plant, autopilot, _tile(sc.surge_force, m), None if cur is None else _tile(cur, m), side
    )
    moving = sc.velocity_if_moving
    ts, xs = _run(loop, _tile(x0, m), horizon_s, step_s)
    c = _clearance(ts, xs, sc.obstacles, moving, m)
    offer(torch.arange(s), c.view(m, s), [f"loiter {_SIDE_NAMES[v]}" for v in _SIDES])

    # stage 2: turn for T1, then hold the course reached
    for t1 in sorted(float(v) for v in turn_s):
        idx = undecided()
        if idx.numel() == 0 or t1 >= horizon_s:
            break
        sub = _Encounters(
            x0[idx],
            sc.surge_force[idx],
            None if cur is None else cur[idx],
            sc.obstacles[idx],
            None if moving is None else moving[idx],
        )
        c, labels = _turn_then_hold(plant, autopilot, sub, t1, horizon_s, step_s)
        offer(idx, c, labels)
    return Avoidability(~entered(best), best, tuple(witness))


def _initial_state(otter: Otter, act: Actuators, sc: ScenarioSet, current: Tensor | None) -> Tensor:
    """x₀ (S, n) of the manoeuvres: the Otter's steady state at the start (in the current),
    the actuators' steady state, the integrator of the course loop at 0."""
    delivered = act.delivered_surge_force(sc.surge_force)
    x_otter = steady_state(otter, delivered, heading=sc.heading, position_ne=sc.start)
    if current is not None:
        x_otter = start_in_current(x_otter, current, sc.heading)
    a0 = act.initial_state(sc.surge_force).to(x_otter.dtype)
    return torch.cat((x_otter, a0, torch.zeros(len(sc), 1, dtype=x_otter.dtype)), dim=-1)


@dataclass(frozen=True)
class _Encounters:
    """The undecided encounters of a stage: x₀, surge force, current, discs, disc velocities."""

    x0: Tensor
    surge_force: Tensor
    current: Tensor | None
    obstacles: Tensor
    velocity: Tensor | None


def _turn_then_hold(
    plant: tuple[Otter, Actuators],
    autopilot: CourseAutopilot,
    sub: _Encounters,
    t1: float,
    horizon_s: float,
    step_s: float,
) -> tuple[Tensor, list[str]]:
    """Turn at full yaw moment to each side for ``t1`` s (none when ``t1`` = 0: straight on),
    then hold the course reached to the horizon: the candidates' clearances (M, n) and labels."""
    n = sub.x0.shape[0]

    def tiled(x: Tensor | None, reps: int) -> Tensor | None:
        return None if x is None else _tile(x, reps)

    t_hold = 0.0
    if t1 > 0:
        m = len(_SIDES)
        side = torch.tensor(_SIDES, dtype=sub.x0.dtype).repeat_interleave(n)
        turn = _Manoeuvre(plant, autopilot, _tile(sub.surge_force, m), tiled(sub.current, m), side)
        ts1, xs1 = _run(turn, _tile(sub.x0, m), t1, step_s)
        c1 = _clearance(ts1, xs1, sub.obstacles, sub.velocity, m)
        start, t_hold = xs1[-1], float(ts1[-1])
        labels = [f"turn {_SIDE_NAMES[v]} {t1:g} s, hold" for v in _SIDES]
        reps = m
    else:
        start = sub.x0
        c1 = torch.full((n,), math.inf, dtype=sub.x0.dtype)
        labels = ["straight"]
        reps = 1
    vel = Otter.velocity_ned(start[..., : OtterState.SIZE])[..., :2]
    hold = vel / safe_norm(vel).clamp(min=1e-9).unsqueeze(-1)
    start = start.clone()
    start[..., -1] = 0.0
    keep = _Manoeuvre(
        plant, autopilot, _tile(sub.surge_force, reps), tiled(sub.current, reps), hold=hold
    )
    ts2, xs2 = _run(keep, start, horizon_s - t_hold, step_s)
    c2 = _clearance(ts2 + t_hold, xs2, sub.obstacles, sub.velocity, reps)
    return torch.minimum(c1, c2).view(reps, n), labels
