"""The Otter closed loop: Otter (23) + LOS (5)–(9) + safeguard (14) + σ + course autopilot.

ONE torchdiffeq ODE function over the state

    x = (Otter state (13): north, east, down [m], q (4), ν (6) | θ [m] | autopilot integral
         | actuator states: none, or the shaft speeds n₁, n₂ [rad/s] with propellers
         | with moving obstacles: the clock t [s], ṫ = 1
         | with SB-MPC: the held behaviour (course offset χ_ca [rad], surge force u₁ [N]), 0 rate)

batched over S scenarios (shape (..., S, 15 + n_a [+ 1])); slice names in
:class:`OtterLoopState`. The clock keeps the closed loop autonomous (as the fused engine needs)
while the obstacles move.
The commanded (u₁, u₆) reach the hull through the actuators
(:mod:`safeguard_nn.vehicles.otter.actuators`): directly, or through the allocation and the
propellers, whose *delivered* (X, N) the trajectory records as its inputs.
The speed v in (8) and (17) is the speed over ground |ṗ| (safe at 0: only the LOS speed
assignment uses it, and the autopilot blends its course measurement to the heading at low speed).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor, nn

from safeguard_nn.geometry.paths import Path
from safeguard_nn.geometry.plane import angle, safe_norm
from safeguard_nn.guidance import record
from safeguard_nn.guidance.law import (
    GuidanceParameters,
    SafeGuidance,
    guide_in_blocks,
    safe_guidance,
)
from safeguard_nn.guidance.los import path_errors_at
from safeguard_nn.guidance.sbmpc import held_guidance
from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.vehicles.closed_loop import apply_to_tables
from safeguard_nn.vehicles.otter.actuators import Actuators, GeneralizedForces
from safeguard_nn.vehicles.otter.autopilot import CourseAutopilot
from safeguard_nn.vehicles.otter.model import Otter, OtterState
from safeguard_nn.vehicles.trajectory import Trajectory

__all__ = ["OtterClosedLoop", "OtterLoopState"]


class OtterLoopState:
    """Named slices of the closed-loop state (..., S, 15 + n_a)."""

    OTTER = slice(0, OtterState.SIZE)
    THETA = OtterState.SIZE
    INTEGRAL = OtterState.SIZE + 1
    SIZE = OtterState.SIZE + 2  #: without actuator states (generalised forces)

    @staticmethod
    def actuators(n_states: int) -> slice:
        """The actuator states of a loop with ``n_states`` of them (before any clock)."""
        return slice(OtterLoopState.SIZE, OtterLoopState.SIZE + n_states)

    @staticmethod
    def clock(n_states: int) -> int:
        """Index of the clock (moving obstacles only): after ``n_states`` actuator states."""
        return OtterLoopState.SIZE + n_states

    @staticmethod
    def behaviour(n_states: int, moving: bool) -> slice:
        """The held SB-MPC behaviour (χ_ca [rad], u₁ [N]): the last two states."""
        start = OtterLoopState.SIZE + n_states + int(moving)
        return slice(start, start + 2)


class OtterClosedLoop(nn.Module):
    """Closed loop of the Otter USV following the safe guidance law (15).

    Args:
        otter: the vessel model.
        autopilot: course autopilot producing u₆.
        path: S reference paths.
        surge_force: constant surge force u₁ [N], (S,).
        saturation: σ of the safeguard.
        obstacles: (S, K, 3) rows (north, east, radius) [m], or None.
        guidance: Δ, μ and the guidance margin.
        current: constant ocean current, NED velocity [m/s], (S, 2), or None.
        actuators: how (u₁, u₆) reach the hull; default generalised forces (the paper's).
        obstacle_velocity: (S, K, 2) constant obstacle velocities [m/s] (the obstacles are
            then the discs at t = 0, and the state carries the clock), or None (static).
        obstacle_side: (S, K) side of κ per obstacle for ``safeguard.side=colreg``.
        behaviour_forces: (S, n_P) surge forces [N] of SB-MPC's speed factors (``guidance=
            sbmpc``), or None. The state then holds the behaviour (χ_ca, u₁) the controller
            chose (:mod:`safeguard_nn.sim.sbmpc`), and the course command is the nominal LOS
            course turned by χ_ca (κ does not act) with the held u₁ as surge force.
    """

    def __init__(
        self,
        otter: Otter,
        autopilot: CourseAutopilot,
        path: Path,
        surge_force: Tensor,
        saturation: Saturation,
        obstacles: Tensor | None = None,
        guidance: GuidanceParameters | None = None,
        current: Tensor | None = None,
        actuators: Actuators | None = None,
        obstacle_velocity: Tensor | None = None,
        obstacle_side: Tensor | None = None,
        behaviour_forces: Tensor | None = None,
    ) -> None:
        super().__init__()
        self.otter = otter
        self.autopilot = autopilot
        self.path = path
        self.saturation = saturation
        self.obstacles = obstacles
        self.params = guidance if guidance is not None else GuidanceParameters()
        self.surge_force: Tensor
        self.register_buffer("surge_force", torch.as_tensor(surge_force).clone())
        self.current = current
        self.actuators = actuators if actuators is not None else GeneralizedForces()
        self.obstacle_velocity = obstacle_velocity
        self.obstacle_side = obstacle_side
        self._act = OtterLoopState.actuators(self.actuators.n_states)
        self._clock = OtterLoopState.clock(self.actuators.n_states)
        self.behaviour_table = behaviour_forces
        self._held = OtterLoopState.behaviour(self.actuators.n_states, self.moving)

    @property
    def moving(self) -> bool:
        """Whether the obstacles move (the state then carries the clock)."""
        return self.obstacle_velocity is not None

    def _parts(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        xo = x[..., OtterLoopState.OTTER]
        theta = x[..., OtterLoopState.THETA]
        nu = xo[..., OtterState.NU]
        heading = Otter.heading_vector(xo)
        vel_ned = Otter.velocity_ned(xo)[..., :2]
        return xo, theta, nu, heading, vel_ned

    def guide(self, x: Tensor) -> SafeGuidance:
        """The guidance law (15) at closed-loop states x (..., S, 15)."""
        xo, theta, nu, heading, vel_ned = self._parts(x)
        p = xo[..., OtterState.NE]
        v = safe_norm(vel_ned)
        obs = None if self.obstacles is None else self.obstacles.to(x.dtype)
        w, clock = None, None
        if self.obstacle_velocity is not None:
            w, clock = self.obstacle_velocity.to(x.dtype), x[..., self._clock]
        side = None if self.obstacle_side is None else self.obstacle_side.to(x.dtype)
        g = safe_guidance(
            self.path,
            obs,
            self.saturation,
            self.params,
            p,
            theta,
            v,
            heading,
            nu[..., 0:2],
            w,
            clock,
            side,
        )
        if self.behaviour_table is None:
            return g
        return held_guidance(g, x[..., self._held.start])

    @property
    def held(self) -> slice | None:
        """Where the state holds SB-MPC's behaviour (χ_ca [rad], u₁ [N]), or None."""
        return None if self.behaviour_table is None else self._held

    def position_velocity(self, xs: Tensor) -> tuple[Tensor, Tensor]:
        """NED position [m] and velocity over ground [m/s] (..., S, 2) at states xs."""
        xo = xs[..., OtterLoopState.OTTER]
        return xo[..., OtterState.NE], Otter.velocity_ned(xo)[..., :2]

    def _inputs(self, x: Tensor, g: SafeGuidance) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """τ on the hull (..., 6), the delivered (u₁, u₆) (..., 2), ξ̇ and the actuator rates."""
        xo = x[..., OtterLoopState.OTTER]
        current = None if self.current is None else self.current.to(x.dtype)
        u6, integral_dot = self.autopilot.yaw_moment(
            g.course, xo, x[..., OtterLoopState.INTEGRAL], current
        )
        if self.behaviour_table is None:
            u1 = self.surge_force.to(x.dtype).expand_as(u6)
        else:
            u1 = x[..., self._held.start + 1]
        tau, act_dot = self.actuators.force(x[..., self._act], u1, u6)
        return tau, torch.stack((tau[..., 0], tau[..., 5]), dim=-1), integral_dot, act_dot

    def _evaluate(self, x: Tensor) -> tuple[Tensor, SafeGuidance, Tensor]:
        """dx/dt, the guidance and the delivered (u₁, u₆) at states x."""
        g = self.guide(x)
        tau, delivered, integral_dot, act_dot = self._inputs(x, g)
        current = None if self.current is None else self.current.to(x.dtype)
        xo_dot = self.otter.rates(x[..., OtterLoopState.OTTER], tau, current)
        parts = [xo_dot, g.nominal.theta_dot.unsqueeze(-1), integral_dot.unsqueeze(-1)]
        if self.actuators.n_states:
            parts.append(act_dot)
        if self.moving:
            parts.append(torch.ones_like(integral_dot).unsqueeze(-1))
        if self.behaviour_table is not None:
            parts.append(torch.zeros_like(x[..., self._held]))
        return torch.cat(parts, dim=-1), g, delivered

    def _extra(self, g: SafeGuidance, delivered: Tensor) -> list[Tensor]:
        """The record's extra columns: u₆, u₁ (actuator states), threshold and feasible
        (moving obstacles)."""
        extra = [delivered[..., 1]]
        if self.actuators.n_states:
            extra.append(delivered[..., 0])
        if self.moving:
            extra.extend(record.moving_extra(g))
        return extra

    def _apply(self, fn: Callable[[Tensor], Tensor], recurse: bool = True) -> OtterClosedLoop:
        """``nn.Module._apply`` plus the tables held as plain attributes (``.to(device)``
        moves them too: :func:`~safeguard_nn.vehicles.closed_loop.apply_to_tables`)."""
        super()._apply(fn, recurse)
        tables = ("obstacles", "obstacle_velocity", "obstacle_side", "current", "behaviour_table")
        apply_to_tables(self, fn, tables)
        return self

    def forward(self, t: Tensor, x: Tensor) -> Tensor:
        """Right-hand side dx/dt at time t [s] (the closed loop is autonomous)."""
        return self._evaluate(x)[0]

    def forward_with_record(self, t: Tensor, x: Tensor) -> tuple[Tensor, Tensor]:
        """dx/dt and the guidance record (..., S, 13 + n) of this evaluation
        (:mod:`safeguard_nn.guidance.record`; extra column: the delivered u₆ [N·m]; with actuator
        states a second one, the delivered u₁ [N]; with moving obstacles two more, the threshold
        of κ and whether it is feasible)."""
        dx, g, delivered = self._evaluate(x)
        return dx, record.pack(g, self._extra(g, delivered))

    def initial_state(self, x_otter: Tensor, theta0: Tensor | None = None) -> Tensor:
        """x₀ from Otter states (S, 13); θ₀ defaults to the closest point of the path; the
        actuators start in the steady state of each surge force (N = 0); the clock (moving
        obstacles) at t = 0."""
        p0 = x_otter[..., OtterState.NE]
        th = self.path.project(p0.detach()) if theta0 is None else theta0
        zero = torch.zeros_like(th)
        parts = [x_otter, th.unsqueeze(-1).to(x_otter.dtype), zero.unsqueeze(-1)]
        if self.actuators.n_states:
            force = self.surge_force.to(x_otter.dtype).expand_as(th)
            parts.append(self.actuators.initial_state(force).to(x_otter.dtype))
        if self.moving:
            parts.append(zero.unsqueeze(-1).to(x_otter.dtype))
        if self.behaviour_table is not None:  # the nominal behaviour (0, P = 1)
            force = self.surge_force.to(x_otter.dtype).expand_as(th)
            parts.append(torch.stack((zero.to(x_otter.dtype), force), -1))
        return torch.cat(parts, -1)

    def trajectory(
        self, t: Tensor, xs: Tensor, rec: Tensor | None = None, constant_guidance: bool = False
    ) -> Trajectory:
        """Assemble the :class:`Trajectory` of solver output xs (N, S, 15) at times t (N,).

        Args:
            t: output times [s], (N,).
            xs: solver output (N, S, 15).
            rec: the guidance records (N, S, 13) of the solver's own evaluations at xs
                (:meth:`forward_with_record`), used instead of evaluating the guidance law
                again when no gradient is recorded. Under a recorded graph the guidance is
                evaluated here (every field differentiable), unless ``constant_guidance``.
            constant_guidance: under a recorded graph, take the guidance outputs (course
                command, κ̄, B, σ, 𝒩, z_o, θ̇, u₆) from ``rec`` as constants of the graph and
                re-evaluate only ε from (p, θ) (eq. 5): the fields that are functions of the
                state (x, p, θ, ε, course, heading, turn rate, speed) keep their gradients.
                The training loss (25)–(28) needs no more
                (:func:`~safeguard_nn.scoring.loss.evaluate_loss`).
        """
        xo, theta, nu, heading, vel_ned = self._parts(xs)
        p = xo[..., OtterState.NE]
        recording = torch.is_grad_enabled() and xs.requires_grad
        u1: Tensor | None
        if rec is None or (recording and not constant_guidance):
            g = guide_in_blocks(self.guide, xs)
            delivered = self._inputs(xs, g)[1]
            u1, u6 = delivered[..., 0], delivered[..., 1]
            r = record.from_guidance(g, self._extra(g, delivered))
            eps = r.eps
        else:
            r = record.unpack(rec)
            u6 = r.extra[..., 0]
            u1 = r.extra[..., 1] if self.actuators.n_states else None
            eps = path_errors_at(self.path, p, theta) if recording else r.eps
        if u1 is None and self.behaviour_table is not None:
            u1 = xs[..., self._held.start + 1]
        elif u1 is None:
            u1 = self.surge_force.to(xs.dtype).expand_as(theta)
        diagnostics = {"theta_dot": r.theta_dot, "z_o": r.z_o, "nu": nu}
        if self.actuators.n_states:
            diagnostics["shaft_speed"] = xs[..., self._act]
        if self.behaviour_table is not None:
            diagnostics["course_offset"] = xs[..., self._held.start]
        diagnostics.update(record.moving_fields(r, 1 + (self.actuators.n_states > 0)))
        return Trajectory(
            t=t,
            x=xs,
            p=p,
            theta=theta,
            course_cmd=r.course,
            nominal_course=r.nominal_course,
            B=r.B,
            sigma=r.sigma,
            nominal=r.nominal_active,
            eps=eps,
            course=angle(vel_ned),
            heading=angle(heading),
            turn_rate=nu[..., 5],
            speed=safe_norm(vel_ned),
            inputs=torch.stack((u1, u6), dim=-1),
            diagnostics=diagnostics,
        )
