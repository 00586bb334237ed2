"""The batched core of every encounter environment: N encounters stepped at once in torch.

A :class:`EncounterBatch` holds N slots; each slot simulates one encounter of a
:class:`~safeguard_nn.gym.world.World` at a time. :meth:`EncounterBatch.step` applies one action
per slot for one control interval Δt (zero-order hold), integrated with the simulator's integrator
(:func:`safeguard_nn.sim.solve.integrate`: torchdiffeq's 3/8-rule ``rk4``) at the vehicle's
step h (unicycle 0.02 s, Otter 0.1 s), without gradients. The course command enters the
dynamics through :mod:`safeguard_nn.gym.commanded`, so the safety filter's κ acts at every rk4
stage. The single environment is the case N = 1 of the same core.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from safeguard_nn.common.device import HOST
from safeguard_nn.errors import ConfigError, SimulationError
from safeguard_nn.geometry.obstacles import clearance, discs_at_clock, entered
from safeguard_nn.geometry.plane import angle, rotate_T, ssa, unit
from safeguard_nn.guidance.kappa import critical_obstacle
from safeguard_nn.guidance.law import course_direction, select_rows
from safeguard_nn.gym.commanded import MODES, CommandedOtter, CommandedUnicycle, select_loop
from safeguard_nn.gym.observation import observation_bounds, observation_vector
from safeguard_nn.gym.world import World
from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.scoring.loss import closed_loop_loss
from safeguard_nn.sim.solve import integrate
from safeguard_nn.vehicles.otter.model import Otter, OtterState
from safeguard_nn.vehicles.otter_closed_loop import OtterLoopState
from safeguard_nn.vehicles.trajectory import Trajectory
from safeguard_nn.vehicles.unicycle import UnicycleClosedLoop

__all__ = ["REWARD_MODES", "Control", "EncounterBatch", "StepResult"]

#: Where the loss terms (26)–(27) are charged: outside 𝒩 (the paper) or at every sample.
REWARD_MODES = ("evasive", "always")


@dataclass(frozen=True)
class Control:
    """How actions become course commands, and the reward.

    Attributes:
        interval_s: control interval Δt [s] (zero-order hold), a multiple of the rk4 step.
        action: ``"offset"``: a ∈ [−1, 1] is the offset δ = a·``max_offset_rad`` to the LOS
            course; ``"course"``: the absolute course χ_c = a·π [rad] (NED).
        max_offset_rad: largest offset δ [rad], in (0, π].
        reward_on: ``"evasive"``: the loss terms (26)–(27) only outside 𝒩 (eq. 19, under the
            reference σ), as in the paper; ``"always"``: at every sample.
        entry_penalty: subtracted from the reward of the step that enters an obstacle.
    """

    interval_s: float = 0.5
    action: str = "offset"
    max_offset_rad: float = math.pi / 2
    reward_on: str = "evasive"
    entry_penalty: float = 1.0e7  # above any measured episode loss: docs/gym.md

    def __post_init__(self) -> None:
        if not (math.isfinite(self.interval_s) and self.interval_s > 0):
            raise ConfigError(f"control_interval_s must be > 0, got {self.interval_s}")
        if self.action not in MODES:
            raise ConfigError(f"action must be one of {MODES}, got {self.action!r}")
        if not 0 < self.max_offset_rad <= math.pi:
            raise ConfigError(f"max_offset_rad must be in (0, pi], got {self.max_offset_rad}")
        if self.reward_on not in REWARD_MODES:
            raise ConfigError(f"reward_on must be one of {REWARD_MODES}, got {self.reward_on!r}")
        if not (math.isfinite(self.entry_penalty) and self.entry_penalty >= 0):
            raise ConfigError(f"entry_penalty must be finite and >= 0, got {self.entry_penalty}")


@dataclass
class StepResult:
    """Per-slot results of a step or a reset: numpy arrays with leading dimension N.

    ``info`` keys: ``clearance_m`` (smallest clearance over the interval's rk4 steps, true
    radii [m]), ``entered`` (:func:`~safeguard_nn.geometry.obstacles.entered` of it), ``B``
    (obs. index 6, unclipped [m]), ``filtered`` (largest angle between the command and the
    applied course over the interval [rad]; 0 without the filter), ``evasive`` (outside 𝒩),
    ``encounter`` (index in the world), ``time_s``, ``position_m`` (N, 2), ``heading_rad``,
    ``course_rad``.
    """

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict[str, np.ndarray]


def _np(t: Tensor) -> np.ndarray:
    return t.detach().to(HOST).numpy().copy()


class EncounterBatch:
    """N encounter slots of one world, simulated together.

    Args:
        world: the encounters and settings (:func:`~safeguard_nn.gym.world.build_world`).
        num: the number of slots N.
        control: actions and reward (:class:`Control`).
    """

    def __init__(self, world: World, num: int, control: Control) -> None:
        if num < 1:
            raise ConfigError(f"the number of environments must be >= 1, got {num}")
        self.world, self.num, self.control = world, int(num), control
        n_sub = round(control.interval_s / world.step_s)
        if n_sub < 1 or abs(n_sub * world.step_s - control.interval_s) > 1e-9:
            raise ConfigError(
                f"control_interval_s={control.interval_s} must be a multiple of the rk4 step "
                f"{world.step_s} s"
            )
        self.substeps = n_sub
        self.max_steps = max(1, math.ceil(world.horizon_s / control.interval_s - 1e-9))
        self.bounds = observation_bounds(world.vehicle)
        dev, dt = world.device, world.dtype
        self.encounter = torch.zeros(self.num, dtype=torch.long, device=dev)
        self.x = world.x0[self.encounter].clone()
        self.time = torch.zeros(self.num, dtype=dt, device=dev)
        self.steps = np.zeros(self.num, dtype=np.int64)
        self.course = unit(world.scenarios.heading[self.encounter]).to(dt)
        self.filter_saturation: Saturation | None = None
        self._build()

    # --- slots and loops ---------------------------------------------------------------------

    def _build(self) -> None:
        w, idx = self.world, self.encounter
        sat = self.filter_saturation if self.filter_saturation is not None else w.saturation
        # unfiltered, the dynamics need no obstacle (only θ̇ of the law): they get none
        dynamics = select_loop(w.loop, idx, sat, self.control.action, self.filtered)
        assert isinstance(dynamics, CommandedUnicycle | CommandedOtter)
        dynamics.command.filtered = self.filtered
        self.dynamics = dynamics
        reference = select_loop(w.loop, idx, w.saturation, None)
        assert not isinstance(reference, CommandedUnicycle | CommandedOtter)
        self.reference = reference
        self.obstacles = w.scenarios.obstacles[idx]  # true radii
        vel = reference.obstacle_velocity
        self.obstacle_velocity = None if vel is None else vel.to(w.dtype)

    def set_filter(self, saturation: Saturation | None) -> None:
        """Switch the safety filter on with σ = ``saturation`` (None: off)."""
        if saturation is not None:
            saturation = saturation.to(self.world.dtype).to(self.world.device)
        self.filter_saturation = saturation
        self._build()

    @property
    def filtered(self) -> bool:
        """Whether the safety filter is on."""
        return self.filter_saturation is not None

    def reset_slots(self, slots: np.ndarray, encounters: np.ndarray) -> None:
        """Start encounter ``encounters[i]`` in slot ``slots[i]`` (its initial state, t = 0)."""
        if len(slots) == 0:
            return
        s = torch.as_tensor(np.asarray(slots, dtype=np.int64), device=self.world.device)
        e = torch.as_tensor(np.asarray(encounters, dtype=np.int64), device=self.world.device)
        if bool(((e < 0) | (e >= self.world.size)).any()):
            raise ConfigError(f"encounter indices must be in [0, {self.world.size}), got {e}")
        self.encounter[s] = e
        self.x[s] = self.world.x0[e]
        self.time[s] = 0.0
        self.steps[np.asarray(slots)] = 0
        self.course[s] = unit(self.world.scenarios.heading[e]).to(self.world.dtype)
        self._build()

    # --- dynamics ----------------------------------------------------------------------------

    def _position(self, x: Tensor) -> Tensor:
        return x[..., OtterState.NE] if self.world.vehicle == "otter" else x[..., 0:2]

    def _clearance(self, x: Tensor, t: Tensor) -> Tensor:
        """Clearance (N,) [m] to the discs at each slot's own time t (true radii)."""
        discs = self.obstacles
        if self.obstacle_velocity is not None:
            discs = discs_at_clock(discs, self.obstacle_velocity, t)
        return clearance(self._position(x).unsqueeze(0), discs)[0]

    def _deviation(self) -> Tensor:
        cmd = self.dynamics.command
        assert cmd.last_command is not None and cmd.last_course is not None
        return angle(rotate_T(cmd.last_command, cmd.last_course)).abs()

    def _frame(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """(heading axis, course over ground direction), unit vectors (N, 2)."""
        if self.world.vehicle == "unicycle":
            return self.course, self.course
        xo = x[..., OtterLoopState.OTTER]
        heading = Otter.heading_vector(xo)
        return heading, course_direction(Otter.velocity_ned(xo)[..., :2], heading)

    def step(self, actions: np.ndarray) -> StepResult:
        """Hold ``actions`` (N,) ∈ [−1, 1] for one control interval in every slot."""
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num), -1.0, 1.0)
        c = self.control
        scale = c.max_offset_rad if c.action == "offset" else math.pi
        cmd = self.dynamics.command
        cmd.value = torch.as_tensor(a * scale, dtype=self.world.dtype, device=self.world.device)
        previous = angle(self._frame(self.x)[1])
        h, f = self.world.step_s, self.dynamics
        x, t = self.x, self.time
        low = torch.full_like(t, math.inf)
        filtered = torch.zeros_like(t)
        grid = torch.arange(self.substeps + 1, dtype=x.dtype, device=x.device) * h
        with torch.no_grad():
            # the simulator's integrator (sim.solve.integrate: rk4 at the vehicle's step) over
            # the interval; the loops are autonomous (moving obstacles' clock is a state)
            xs = integrate(f, x, grid, "rk4", {"step_size": h})
            for k in range(self.substeps + 1):
                f.guide(xs[k])  # the applied course at each step's start and the interval's end
                filtered = torch.maximum(filtered, self._deviation())
                if k > 0:
                    t = t + h
                    low = torch.minimum(low, self._clearance(xs[k], t))
            x = xs[-1]
        if not bool(torch.isfinite(x).all()):
            bad = (~torch.isfinite(x)).any(dim=-1).nonzero().flatten().tolist()
            raise SimulationError(f"non-finite state in slots {bad} at t = {float(t.max()):.3f} s")
        self.x, self.time = x, t
        self.steps += 1
        if self.world.vehicle == "unicycle":
            assert cmd.last_course is not None
            self.course = cmd.last_course.clone()
        obs, parts = self._observe()
        hit = entered(low)
        if self.world.vehicle == "unicycle":
            omega = ssa(angle(self.course) - previous) / c.interval_s
        else:
            omega = x[..., OtterState.R]
        reward = -c.interval_s * self._loss(parts["eps"], parts["nominal"], omega)
        reward = reward - c.entry_penalty * hit.to(reward.dtype)
        terminated = _np(hit)
        truncated = (self.steps >= self.max_steps) & ~terminated
        info = self._info(parts, low, hit, filtered)
        return StepResult(obs, _np(reward), terminated, truncated, info)

    def _loss(self, eps: Tensor, nominal: Tensor, omega: Tensor) -> Tensor:
        """l₁ + l₂ of eqs. (26)–(27) at the end of the interval, per slot
        (:func:`~safeguard_nn.scoring.loss.closed_loop_loss` on that one sample)."""
        if self.control.reward_on == "always":
            nominal = torch.zeros_like(nominal)
        x2 = torch.stack((self.x, self.x))

        def two(v: Tensor) -> Tensor:
            return torch.stack((v, v))

        # two equal samples: the loss sums over samples k >= 1, i.e. this one; the fields it
        # does not read (course, B, sigma, ...) are placeholders
        traj = Trajectory(
            t=torch.zeros(2, dtype=self.x.dtype, device=self.x.device),
            x=x2,
            p=two(self._position(self.x)),
            theta=two(self.time),
            course_cmd=two(eps),
            nominal_course=two(eps),
            B=two(omega),
            sigma=two(omega),
            nominal=two(nominal),
            eps=two(eps),
            course=two(omega),
            heading=two(omega),
            turn_rate=two(omega),
            speed=two(omega),
        )
        loss = closed_loop_loss(traj, self.world.weights)
        return loss.cross_track + loss.turn_rate

    # --- observation -------------------------------------------------------------------------

    def _observe(self) -> tuple[np.ndarray, dict[str, Tensor]]:
        x, w = self.x, self.world
        with torch.no_grad():
            g = self.reference.guide(x)
            axis, course = self._frame(x)
            p = self._position(x)
            discs = self.obstacles
            margin = w.guidance.safety_margin_m
            discs = torch.cat((discs[..., :2], discs[..., 2:] + margin), dim=-1)
            if self.obstacle_velocity is not None:
                discs = discs_at_clock(discs, self.obstacle_velocity, self.time)
            B, z_o, idx = critical_obstacle(p, discs)
            if self.obstacle_velocity is None:
                w_o = torch.zeros_like(z_o)
            else:
                w_o = select_rows(self.obstacle_velocity, idx)
            if isinstance(self.reference, UnicycleClosedLoop):
                velocities = self.reference.speed.to(x.dtype).unsqueeze(-1)
            else:
                nu = x[..., OtterState.NU]
                velocities = torch.stack((nu[..., 0], nu[..., 1], nu[..., 5]), dim=-1)
        obs = observation_vector(
            g.nominal.eps,
            g.nominal.tau,
            course,
            axis,
            g.nominal.course,
            B,
            z_o,
            w_o,
            velocities,
            self.bounds,
        )
        parts = {
            "eps": g.nominal.eps,
            "nominal": g.nominal_active,
            "B": B,
            "p": p,
            "heading": angle(axis),
            "course": angle(course),
        }
        return obs, parts

    def _info(
        self, parts: dict[str, Tensor], low: Tensor, hit: Tensor, filtered: Tensor
    ) -> dict[str, np.ndarray]:
        return {
            "clearance_m": _np(low),
            "entered": _np(hit),
            "B": _np(parts["B"]),
            "filtered": _np(filtered),
            "evasive": _np(~parts["nominal"]),
            "encounter": _np(self.encounter),
            "time_s": _np(self.time),
            "position_m": _np(parts["p"]),
            "heading_rad": _np(parts["heading"]),
            "course_rad": _np(parts["course"]),
        }

    def observe(self) -> StepResult:
        """Observations and infos of the current states (after a reset: reward 0, not done)."""
        obs, parts = self._observe()
        low = self._clearance(self.x, self.time)
        hit = entered(low)
        info = self._info(parts, low, hit, torch.zeros_like(low))
        none = np.zeros(self.num, dtype=bool)
        return StepResult(obs, np.zeros(self.num), none, none.copy(), info)
