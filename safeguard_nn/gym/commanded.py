"""Closed loops whose course is an external command (the action), optionally safeguarded by κ.

The package's closed loops (:class:`~safeguard_nn.vehicles.unicycle.UnicycleClosedLoop`,
:class:`~safeguard_nn.vehicles.otter_closed_loop.OtterClosedLoop`) steer by the course that
their ``guide(x)`` returns: κ(κ̄, z_o, σ), eq. (15). The subclasses here override ``guide`` only:
the course becomes the command z of the current control interval,

- ``mode="offset"``: z = R(δ) κ̄(x), the LOS course turned by the held offset δ [rad] (δ = 0 is
  the LOS course itself, so with the filter the loop is exactly the package's law (15));
- ``mode="course"``: z = (cos χ_c, sin χ_c), the held absolute course χ_c [rad] (NED),

and with the safety filter on it is κ(z, z_o, s), eq. (14), with the threshold s (σ, or σ plus
the moving-obstacle term) and the side rule of the same law
(:func:`~safeguard_nn.guidance.kappa.safeguard`, the function the closed loops use), evaluated
at **every** call, i.e. at every rk4 stage. Everything else (θ̇ of eq. (9), the Otter's
autopilot, actuators, currents, the clock of moving obstacles) is the base class's, unchanged;
the base classes themselves are not modified.
"""

from __future__ import annotations

from dataclasses import replace

import torch
from torch import Tensor, nn

from safeguard_nn.geometry.obstacles import discs_at_clock
from safeguard_nn.geometry.paths import Path
from safeguard_nn.geometry.plane import rotate, unit
from safeguard_nn.guidance.kappa import critical_obstacle, safeguard
from safeguard_nn.guidance.law import (
    GuidanceParameters,
    SafeGuidance,
    course_direction,
    select_rows,
)
from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.vehicles.otter.actuators import Actuators
from safeguard_nn.vehicles.otter.autopilot import CourseAutopilot
from safeguard_nn.vehicles.otter.model import Otter, OtterState
from safeguard_nn.vehicles.otter_closed_loop import OtterClosedLoop, OtterLoopState
from safeguard_nn.vehicles.unicycle import UnicycleClosedLoop, UnicycleState

__all__ = [
    "MODES",
    "Command",
    "CommandedOtter",
    "CommandedUnicycle",
    "commanded_course",
    "select_loop",
]

#: Action modes: an offset to the LOS course, or an absolute course.
MODES = ("offset", "course")


def commanded_course(mode: str, value: Tensor, nominal_course: Tensor) -> Tensor:
    """The command z (..., S, 2): R(δ)κ̄ for ``mode="offset"``, (cos χ_c, sin χ_c) for
    ``"course"``; ``value`` (S,) holds δ or χ_c [rad]."""
    if mode == "offset":
        return rotate(unit(value).to(nominal_course.dtype), nominal_course)
    return unit(value).to(nominal_course.dtype).expand_as(nominal_course)


def _obstacle_sides(
    loop: UnicycleClosedLoop | OtterClosedLoop, p: Tensor, clock: Tensor | None
) -> Tensor | None:
    """The COLREG side of the critical obstacle (``safeguard.side=colreg``), as the law takes it
    (:func:`~safeguard_nn.guidance.law.safe_guidance`: the discs with the guidance margin, at
    the clock's time), or None for every other side rule."""
    side_table, obstacles = loop.obstacle_side, loop.obstacles
    if loop.params.side != "colreg" or side_table is None or obstacles is None:
        return None
    discs = obstacles.to(p.dtype)
    discs = torch.cat((discs[..., :2], discs[..., 2:] + loop.params.safety_margin_m), -1)
    if loop.obstacle_velocity is not None and clock is not None:
        discs = discs_at_clock(discs, loop.obstacle_velocity.to(p.dtype), clock)
    _, _, idx = critical_obstacle(p, discs)
    return select_rows(side_table.to(p.dtype).unsqueeze(-1), idx).squeeze(-1)


class Command:
    """The command of one control interval and what the last ``guide`` call applied.

    Attributes:
        mode: one of :data:`MODES`.
        value: (S,) the held offset δ or course χ_c [rad].
        filtered: whether κ acts on the command (the safety filter).
        last_command, last_course: z and the course applied at the last ``guide`` call.
    """

    def __init__(self, mode: str, batch: int, dtype: torch.dtype, device: torch.device) -> None:
        if mode not in MODES:
            raise ValueError(f"action must be one of {MODES}, got {mode!r}")
        self.mode = mode
        self.value = torch.zeros(batch, dtype=dtype, device=device)
        self.filtered = False
        self.last_command: Tensor | None = None
        self.last_course: Tensor | None = None

    def apply(
        self,
        g: SafeGuidance,
        side_tolerance: float,
        side_reference: Tensor | None = None,
        side_override: Tensor | None = None,
    ) -> SafeGuidance:
        """``g`` with its course replaced by z, or by κ(z, z_o, s) with the filter on."""
        z = commanded_course(self.mode, self.value, g.nominal.course)
        course = z
        if self.filtered:
            course = safeguard(z, g.z_o, g.threshold, side_tolerance, side_reference, side_override)
        self.last_command, self.last_course = z, course
        return replace(g, course=course)


class CommandedUnicycle(UnicycleClosedLoop):
    """The unicycle ṗ = v z (unfiltered) or ṗ = v κ(z, z_o, s) (filtered), θ̇ from (9).

    Args: those of :class:`~safeguard_nn.vehicles.unicycle.UnicycleClosedLoop` and ``mode``
    (:data:`MODES`); ``saturation`` is the filter's σ (computed but unused without the filter).
    """

    def __init__(
        self,
        path: Path,
        speed: Tensor,
        saturation: Saturation,
        obstacles: Tensor | None,
        guidance: GuidanceParameters,
        obstacle_velocity: Tensor | None,
        obstacle_side: Tensor | None,
        mode: str,
    ) -> None:
        super().__init__(
            path, speed, saturation, obstacles, guidance, obstacle_velocity, obstacle_side
        )
        self.command = Command(mode, path.batch_size, path.start.dtype, path.start.device)

    def guide(self, x: Tensor) -> SafeGuidance:
        """The base law at x, with the course replaced by the (filtered) command."""
        g = super().guide(x)
        if not self.command.filtered:
            return self.command.apply(g, self.params.side_tolerance)
        clock = x[..., UnicycleState.CLOCK] if self.moving else None
        rule = _obstacle_sides(self, x[..., UnicycleState.P], clock)
        return self.command.apply(g, self.params.side_tolerance, None, rule)


class CommandedOtter(OtterClosedLoop):
    """The Otter whose autopilot follows the command z (unfiltered) or κ(z, z_o, s) (filtered).

    With ``safeguard.side`` ``course``/``colreg`` the side of κ comes from the course over
    ground (:func:`~safeguard_nn.guidance.law.course_direction`), as in the package's Otter
    safeguard. Args: those of
    :class:`~safeguard_nn.vehicles.otter_closed_loop.OtterClosedLoop` and ``mode``.
    """

    def __init__(
        self,
        otter: Otter,
        autopilot: CourseAutopilot,
        path: Path,
        surge_force: Tensor,
        saturation: Saturation,
        obstacles: Tensor | None,
        guidance: GuidanceParameters,
        current: Tensor | None,
        actuators: Actuators,
        obstacle_velocity: Tensor | None,
        obstacle_side: Tensor | None,
        mode: str,
    ) -> None:
        super().__init__(
            otter,
            autopilot,
            path,
            surge_force,
            saturation,
            obstacles,
            guidance,
            current,
            actuators,
            obstacle_velocity,
            obstacle_side,
        )
        self.command = Command(mode, path.batch_size, path.start.dtype, path.start.device)

    def guide(self, x: Tensor) -> SafeGuidance:
        """The base law at x, with the course replaced by the (filtered) command."""
        g = super().guide(x)
        if not self.command.filtered:
            return self.command.apply(g, self.params.side_tolerance)
        xo = x[..., OtterLoopState.OTTER]
        side_ref = None
        if self.params.side in ("course", "colreg"):
            heading = Otter.heading_vector(xo)
            velocity = rotate(heading, xo[..., OtterState.NU][..., 0:2])
            side_ref = course_direction(velocity, heading)
        clock = x[..., OtterLoopState.clock(self.actuators.n_states)] if self.moving else None
        rule = _obstacle_sides(self, xo[..., OtterState.NE], clock)
        offset = self.params.side_offset(side_ref is not None)
        return self.command.apply(g, offset, side_ref, rule)


def _take(t: Tensor | None, idx: Tensor) -> Tensor | None:
    return None if t is None else t[idx]


def select_loop(
    pool: nn.Module,
    idx: Tensor,
    saturation: Saturation,
    mode: str | None,
    obstacles_needed: bool = True,
) -> UnicycleClosedLoop | OtterClosedLoop:
    """A closed loop over the encounters ``idx`` (S,) of the pool's loop (M encounters).

    ``mode`` None gives the package's own closed loop (the reference law, with ``saturation``);
    a mode (:data:`MODES`) the commanded loop (``saturation`` is then the filter's σ).
    ``obstacles_needed=False`` leaves the obstacles out of the loop (their motion stays, so the
    state keeps its clock): an unfiltered commanded loop needs only θ̇ of the law, and skips
    the critical obstacle, σ and κ at every stage.
    """
    if not isinstance(pool, UnicycleClosedLoop | OtterClosedLoop):
        raise TypeError(f"not a closed loop of the package: {type(pool).__name__}")
    p = pool.path
    path = Path(p.start[idx], p.origin[idx], p.heading[idx], p.curvature[idx])
    obstacles = _take(pool.obstacles, idx) if obstacles_needed else None
    velocity = _take(pool.obstacle_velocity, idx)
    side = _take(pool.obstacle_side, idx)
    if isinstance(pool, UnicycleClosedLoop):
        speed = pool.speed[idx]
        uni = (path, speed, saturation, obstacles, pool.params, velocity, side)
        loop = UnicycleClosedLoop(*uni) if mode is None else CommandedUnicycle(*uni, mode)
        loop.discrete_step_s = pool.discrete_step_s  # safeguard.discrete_guarantee travels with it
        return loop
    force, current = pool.surge_force[idx], _take(pool.current, idx)
    args = (pool.otter, pool.autopilot, path, force, saturation, obstacles, pool.params)
    otter = (*args, current, pool.actuators, velocity, side)
    return OtterClosedLoop(*otter) if mode is None else CommandedOtter(*otter, mode)
