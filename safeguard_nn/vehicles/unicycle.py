"""The unicycle closed loop (17) as a torchdiffeq ODE function."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from safeguard_nn.geometry.paths import Path
from safeguard_nn.geometry.plane import angle
from safeguard_nn.guidance import record
from safeguard_nn.guidance.kappa import discrete_margin
from safeguard_nn.guidance.law import (
    GuidanceParameters,
    SafeGuidance,
    guide_in_blocks,
    safe_guidance,
)
from safeguard_nn.guidance.sbmpc import held_guidance
from safeguard_nn.saturation.laws import Saturation, TanhSaturation
from safeguard_nn.vehicles.closed_loop import apply_to_tables
from safeguard_nn.vehicles.trajectory import Trajectory, central_rate

__all__ = ["UnicycleClosedLoop", "UnicycleState"]


class UnicycleState:
    """Named slices of the unicycle state x = (p_north [m], p_east [m], θ [, t] [, χ_ca, v]),
    shape (..., S, 3), or (..., S, 4) with moving obstacles: the clock t [s] (ṫ = 1), which
    keeps the closed loop autonomous (the fused engine needs that) while the obstacles move;
    with SB-MPC two more, the held behaviour (course offset χ_ca [rad], speed v [m/s])."""

    P = slice(0, 2)
    THETA = 2
    SIZE = 3
    CLOCK = 3  #: only with moving obstacles

    @staticmethod
    def pack(p: Tensor, theta: Tensor, clock: Tensor | None = None) -> Tensor:
        """Build x from p (..., 2), θ (...) and, with moving obstacles, the clock t (...)."""
        parts = [p, theta.unsqueeze(-1)]
        if clock is not None:
            parts.append(clock.unsqueeze(-1))
        return torch.cat(parts, dim=-1)

    @staticmethod
    def behaviour(moving: bool) -> slice:
        """The held SB-MPC behaviour (χ_ca [rad], v [m/s]): the last two states."""
        start = UnicycleState.SIZE + int(moving)
        return slice(start, start + 2)


class UnicycleClosedLoop(nn.Module):
    """ṗ = v κ(κ̄(p, θ), z_o(p), σ(B(p), y)), θ̇ from (9): the closed loop (17).

    The speed over ground v > 0 is constant per scenario. The saturation's extra input y uses the
    nominal course κ̄ as the unicycle's body axis (the unicycle has no heading state and its
    course is the output of the law), with (ν₁, ν₂) = (v, 0).

    Args:
        path: S reference paths.
        speed: speed over ground v [m/s], (S,) or scalar.
        saturation: σ; defaults to ``TanhSaturation(3.0)``.
        obstacles: (S, K, 3) rows (north, east, radius) [m], or None (no safeguard).
        guidance: Δ, μ and the guidance margin.
        obstacle_velocity: (S, K, 2) constant obstacle velocities [m/s] (the obstacles are
            then the discs at t = 0, and the state carries the clock), or None (static).
        obstacle_side: (S, K) side of κ per obstacle for ``safeguard.side=colreg``.
        discrete_step_s: the rk4 step h [s] the discrete-time margin is sized for (the step
            the loop is integrated with, for the claim to hold), for the discrete-time
            guarantee (``safeguard.discrete_guarantee``): the safeguard then acts on discs
            enlarged by :func:`~safeguard_nn.guidance.kappa.discrete_margin`, so that no rk4
            step from outside a true disc ends inside it, for any weights (static obstacles;
            None: the paper's law on the true discs).
        behaviour_speeds: (S, n_P) speeds [m/s] of SB-MPC's speed factors (``guidance=sbmpc``),
            or None. The state then holds the behaviour (χ_ca, v) the controller chose
            (:mod:`safeguard_nn.sim.sbmpc`): the course is the nominal LOS course turned by
            χ_ca (κ does not act), the speed the held v.
    """

    #: Inductor options of the fused engine's compiled stage from ``aoti.PARALLEL_MIN_ROWS``
    #: rows on (:func:`safeguard_nn.sim._fused.aoti.stage_options`): Inductor's tiling heuristic
    #: keeps
    #: loops with many strided loads (the piece and obstacle tables) scalar; over 10,000
    #: unicycles vectorising them is faster (docs/benchmarks.md step 19), on Otter batches it
    #: is slower, so only this closed loop asks for it.
    large_batch_stage_options: ClassVar[Mapping[str, Any]] = MappingProxyType(
        {"cpp.enable_tiling_heuristics": False}
    )

    def __init__(
        self,
        path: Path,
        speed: Tensor | float,
        saturation: Saturation | None = None,
        obstacles: Tensor | None = None,
        guidance: GuidanceParameters | None = None,
        obstacle_velocity: Tensor | None = None,
        obstacle_side: Tensor | None = None,
        discrete_step_s: float | None = None,
        behaviour_speeds: Tensor | None = None,
    ) -> None:
        super().__init__()
        if discrete_step_s is not None and obstacle_velocity is not None:
            raise ValueError("the discrete-time margin holds for static obstacles only")
        self.discrete_step_s = discrete_step_s
        self.path = path
        self.saturation = saturation if saturation is not None else TanhSaturation(3.0)
        self.params = guidance if guidance is not None else GuidanceParameters()
        v = torch.as_tensor(speed, dtype=path.start.dtype).expand(path.batch_size).clone()
        self.speed: Tensor
        self.register_buffer("speed", v)
        self.obstacles = obstacles
        self.obstacle_velocity = obstacle_velocity
        self.obstacle_side = obstacle_side
        self.behaviour_table = behaviour_speeds
        self._held = UnicycleState.behaviour(self.moving)

    @property
    def held(self) -> slice | None:
        """Where the state holds SB-MPC's behaviour (χ_ca [rad], v [m/s]), or None."""
        return None if self.behaviour_table is None else self._held

    def _speed(self, x: Tensor) -> Tensor:
        """The speed v [m/s] (..., S) at states x: the scenario's, or SB-MPC's held one."""
        if self.behaviour_table is None:
            return self.speed.to(x.dtype).expand_as(x[..., UnicycleState.THETA])
        return x[..., self._held.start + 1]

    def position_velocity(self, xs: Tensor) -> tuple[Tensor, Tensor]:
        """NED position [m] and velocity [m/s] (..., S, 2) at states xs."""
        return xs[..., UnicycleState.P], self._speed(xs).unsqueeze(-1) * self.guide(xs).course

    @property
    def moving(self) -> bool:
        """Whether the obstacles move (the state then carries the clock)."""
        return self.obstacle_velocity is not None

    def guide(self, x: Tensor) -> SafeGuidance:
        """Evaluate the guidance law at states x (..., S, 3) (4 with the clock)."""
        p, theta = x[..., UnicycleState.P], x[..., UnicycleState.THETA]
        v = self._speed(x)
        vel = torch.stack((v, torch.zeros_like(v)), dim=-1)
        obs = None if self.obstacles is None else self.obstacles.to(x.dtype)
        if obs is not None and self.discrete_step_s is not None:
            obs = self._with_discrete_margin(obs)
        w, clock = None, None
        if self.obstacle_velocity is not None:
            w, clock = self.obstacle_velocity.to(x.dtype), x[..., UnicycleState.CLOCK]
        side = None if self.obstacle_side is None else self.obstacle_side.to(x.dtype)
        g = safe_guidance(
            self.path, obs, self.saturation, self.params, p, theta, v, None, vel, w, clock, side
        )
        if self.behaviour_table is None:
            return g
        return held_guidance(g, x[..., self._held.start])

    def _with_discrete_margin(self, obs: Tensor) -> Tensor:
        """The discs (S, K, 3) enlarged by :func:`~safeguard_nn.guidance.kappa.discrete_margin`
        for the rk4 step ``discrete_step_s``, so that no step enters a true disc."""
        assert self.discrete_step_s is not None
        speed = self.speed.to(obs.dtype).unsqueeze(-1)  # (S, 1)
        radius = obs[..., 2]
        bound = self.saturation.slope_bound(speed)
        margin = discrete_margin(self.discrete_step_s, speed, radius, bound)
        return torch.cat((obs[..., :2], (radius + margin).unsqueeze(-1)), dim=-1)

    def discrete_claim_failures(self) -> tuple[int, int]:
        """Where the discrete-time claim's hypotheses fail (docs/safety.md): the number of
        discs with 3hU ≥ r, and of pairs of distinct enlarged discs of one encounter that
        overlap (the margin then still acts, without the guarantee; the copies that pad an
        encounter's obstacle list are one disc). (0, 0) without the margin."""
        if self.obstacles is None or self.discrete_step_s is None:
            return 0, 0
        obs = self.obstacles
        speed = self.speed.to(obs.dtype).unsqueeze(-1)  # (S, 1)
        steep = int((3.0 * self.discrete_step_s * speed >= obs[..., 2]).sum())
        big = self._with_discrete_margin(obs)
        apart = torch.cdist(big[..., :2], big[..., :2])
        gap = apart - big[..., 2, None] - big[..., None, 2]
        same = (apart == 0) & (obs[..., 2, None] == obs[..., None, 2])  # a padding copy
        pairs = torch.triu((gap < 0) & ~same, diagonal=1)
        return steep, int(pairs.sum())

    def _apply(self, fn: Callable[[Tensor], Tensor], recurse: bool = True) -> UnicycleClosedLoop:
        """``nn.Module._apply`` plus the tables held as plain attributes (``.to(device)``
        moves them too: :func:`~safeguard_nn.vehicles.closed_loop.apply_to_tables`)."""
        super()._apply(fn, recurse)
        tables = ("obstacles", "obstacle_velocity", "obstacle_side", "behaviour_table")
        apply_to_tables(self, fn, tables)
        return self

    def forward(self, t: Tensor, x: Tensor) -> Tensor:
        """Right-hand side dx/dt of (17) at time t [s] (unused: the system is autonomous)."""
        return self._rates(x, self.guide(x))

    def forward_with_record(self, t: Tensor, x: Tensor) -> tuple[Tensor, Tensor]:
        """dx/dt and the guidance record (..., S, 12) of this evaluation
        (:mod:`safeguard_nn.guidance.record`; with moving obstacles two extra columns, the
        threshold s of κ and whether it is feasible)."""
        g = self.guide(x)
        return self._rates(x, g), record.pack(g, record.moving_extra(g) if self.moving else ())

    def _rates(self, x: Tensor, g: SafeGuidance) -> Tensor:
        v = self._speed(x)
        clock = torch.ones_like(g.nominal.theta_dot) if self.moving else None
        dx = UnicycleState.pack(v.unsqueeze(-1) * g.course, g.nominal.theta_dot, clock)
        if self.behaviour_table is None:
            return dx
        return torch.cat((dx, torch.zeros_like(x[..., self._held])), dim=-1)

    def initial_state(self, p0: Tensor, theta0: Tensor | None = None) -> Tensor:
        """x₀ from start positions p0 (S, 2); θ₀ defaults to the closest point of the path;
        the clock (moving obstacles) starts at t = 0."""
        p0 = p0.to(self.path.start.dtype)
        th = self.path.project(p0) if theta0 is None else theta0.to(p0.dtype)
        x0 = UnicycleState.pack(p0, th, torch.zeros_like(th) if self.moving else None)
        if self.behaviour_table is None:
            return x0
        held = torch.stack((torch.zeros_like(th), self.speed.to(th.dtype).expand_as(th)), -1)
        return torch.cat((x0, held), dim=-1)  # the nominal behaviour (0, P = 1)

    def trajectory(
        self, t: Tensor, xs: Tensor, rec: Tensor | None = None, constant_guidance: bool = False
    ) -> Trajectory:
        """Assemble the :class:`Trajectory` of solver output xs (N, S, 3) at times t (N,).

        Args:
            t: output times [s], (N,).
            xs: solver output (N, S, 3): positions [m] and θ (N, S, 4 with the clock).
            rec: the guidance records (N, S, 12) of the solver's own evaluations at xs
                (:meth:`forward_with_record`), used instead of evaluating the guidance again
                when no gradient is recorded.
            constant_guidance: no effect: under a recorded graph the guidance is always
                evaluated here, because the unicycle's course and its rate (the loss's turn
                rate) are outputs of the guidance law.
        """
        if rec is None or (torch.is_grad_enabled() and xs.requires_grad):
            g = guide_in_blocks(self.guide, xs)
            r = record.from_guidance(g, record.moving_extra(g) if self.moving else ())
        else:
            r = record.unpack(rec)
        course = angle(r.course)
        v = self._speed(xs)
        diagnostics = {"theta_dot": r.theta_dot, "z_o": r.z_o, **record.moving_fields(r, 0)}
        if self.behaviour_table is not None:
            diagnostics["course_offset"] = xs[..., self._held.start]
        return Trajectory(
            t=t,
            x=xs,
            p=xs[..., UnicycleState.P],
            theta=xs[..., UnicycleState.THETA],
            course_cmd=r.course,
            nominal_course=r.nominal_course,
            B=r.B,
            sigma=r.sigma,
            nominal=r.nominal_active,
            eps=r.eps,
            course=course,
            heading=course,
            turn_rate=central_rate(t, course),
            speed=v,
            diagnostics=diagnostics,
        )
