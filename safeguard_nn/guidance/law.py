"""The complete safe guidance law (15): LOS + θ update + safeguard κ + saturation σ."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import TypeVar

import torch
from torch import Tensor

from safeguard_nn.geometry.obstacles import discs_at_clock
from safeguard_nn.geometry.paths import Path
from safeguard_nn.geometry.plane import S, dot, rotate, rotate_T, safe_norm, where_chain
from safeguard_nn.guidance.colreg import STATIC_SPEED_MPS
from safeguard_nn.guidance.kappa import (
    UNROLL_OBSTACLES,
    boundary_offset,
    critical_obstacle,
    in_nominal_set,
    moving_threshold,
    safeguard,
)
from safeguard_nn.guidance.los import NominalGuidance, nominal_guidance
from safeguard_nn.guidance.velocity_obstacle import TurnModel, velocity_obstacle_filter
from safeguard_nn.saturation.laws import Saturation

__all__ = [
    "BLOCK_ROWS",
    "COURSE_BLEND_SPEED",
    "SIDES",
    "GuidanceParameters",
    "SafeGuidance",
    "course_direction",
    "guide_in_blocks",
    "safe_guidance",
    "select_rows",
]

#: Choices of :attr:`GuidanceParameters.side` ("sgn" is accepted for "nominal" in configs).
SIDES = ("nominal", "course", "colreg")

#: Speed over ground [m/s] below which :func:`course_direction` blends to the heading.
COURSE_BLEND_SPEED = 0.1


def course_direction(velocity: Tensor, heading: Tensor) -> Tensor:
    """Unit direction of the course over ground (..., 2), blended to the heading h at rest.

    d = v + (1 − w) U_b h with w = clamp(|v| / U_b, 0, 1) and U_b = :data:`COURSE_BLEND_SPEED`,
    normalised: exactly v/|v| for |v| ≥ U_b, h at rest.

    Args:
        velocity: horizontal velocity over ground v in NED (..., 2) [m/s].
        heading: unit heading vector h (..., 2).
    """
    speed = safe_norm(velocity)
    w = torch.clamp(speed / COURSE_BLEND_SPEED, 0.0, 1.0)
    d = velocity + ((1.0 - w) * COURSE_BLEND_SPEED).unsqueeze(-1) * heading
    return d / safe_norm(d).clamp(min=1e-12).unsqueeze(-1)


#: Rows (output times × scenarios) per block of :func:`guide_in_blocks`: big enough that the
#: per-operation overhead is amortised, small enough that the intermediates stay in cache
#: (docs/benchmarks.md, "Trajectory assembly").
BLOCK_ROWS = 1 << 15

_D = TypeVar("_D")


@dataclass(frozen=True)
class GuidanceParameters:
    """Tuning of the LOS law.

    Attributes:
        lookahead_m: lookahead distance Δ > 0 [m], eq. (7).
        mu: gradient-feedback gain μ ≥ 0 of the update law (9) [1/s for arc-length paths].
        safety_margin_m: added to every obstacle radius *for guidance only* [m] (scoring
            always uses the true radius).
        side_tolerance: tie band δ of the evasion side in κ, eq. (14) [-]: the side is +Sζ
            while κ̄ᵀSz_o ≥ −δ (see :func:`~safeguard_nn.guidance.kappa.safeguard`).
            0 is the paper's sgn; the default 1e-4 makes exactly head-on encounters immune to
            rounding and integrator-stage noise (docs/decisions.md).
        side: what decides the evasion side of κ: ``"nominal"`` is the paper's sgn(κ̄ᵀSz_o);
            ``"course"`` takes sgn(χ̂ᵀSz_o) from the vehicle's own course over ground χ̂, so
            the side cannot flip while the vehicle is evasive (the commanded course stays on
            the side the vehicle is already turning to; docs/otter_safety.md). For the unicycle,
            whose course *is* the command, both are the same law. ``"colreg"``: the side
            COLREG Rules 13–15 and 17 prescribe for a moving obstacle (starboard for head-on
            and crossing, :mod:`safeguard_nn.guidance.colreg`); where no rule fixes it (static
            obstacles, overtaking), the ``"course"`` side for a vehicle with a body axis (the
            Otter) and the ``"nominal"`` one otherwise.
        tracking_error_rad: bound ē [rad] on the course-over-ground tracking error that the
            safeguard absorbs, 0 ≤ ē < π/2: σ = tanh(B / a + atanh(sin ē)), which is sin ē on
            the true boundary (:func:`~safeguard_nn.guidance.kappa.boundary_offset`; 0: the
            paper's σ).
        starboard_band_rad: β ∈ [0, π/2) [rad] of the side taken from the vessel's own course
            (``side="course"``, and ``"colreg"`` where no rule applies): the side is port (+Sζ)
            only where the course points more than β to port of the line of centres
            (χ̂ᵀSz_o ≥ sin β), starboard otherwise — so a course within β of head-on turns to
            starboard (COLREG Rule 14(c): in doubt, assume head-on). The Otter's course over
            ground first swings *against* a yaw moment (its sway response is non-minimum-phase,
            ~0.01° here), which flipped a tie band of 1e-4 back and forth at head-on starts and
            made the side a matter of the step size (issue 33); a band far wider than that
            swing decides it once. 0: the tie band ``side_tolerance`` as for the nominal side.
        velocity_obstacle: with moving obstacles, filter κ's course through
            :func:`~safeguard_nn.guidance.velocity_obstacle.velocity_obstacle_filter`: κ's
            course where its straight line clears every moving target for good, else the
            nearest course that does (targets at any speed, several at once).
        turn: how the vehicle reaches a course, for the filter (the Otter's turn model; the
            default: at once, the unicycle). With ``side="colreg"`` the filter searches the
            starboard turns first where a rule asks one.
    """

    lookahead_m: float = 20.0
    mu: float = 0.5
    safety_margin_m: float = 0.0
    side_tolerance: float = 1e-4
    side: str = "nominal"
    tracking_error_rad: float = 0.0
    starboard_band_rad: float = 0.0
    velocity_obstacle: bool = False
    turn: TurnModel = field(default_factory=TurnModel)

    def __post_init__(self) -> None:
        if not self.lookahead_m > 0 or self.lookahead_m != self.lookahead_m:
            raise ValueError(f"guidance.lookahead_m must be > 0, got {self.lookahead_m}")
        if not self.mu >= 0:
            raise ValueError(f"guidance.mu must be >= 0, got {self.mu}")
        if not self.safety_margin_m >= 0:
            raise ValueError(f"guidance.safety_margin_m must be >= 0, got {self.safety_margin_m}")
        if not 0 <= self.side_tolerance < 1:
            raise ValueError(
                f"guidance.side_tolerance must be in [0, 1), got {self.side_tolerance}"
            )
        if self.side not in SIDES:
            raise ValueError(f"safeguard.side must be one of {SIDES}, got {self.side!r}")
        if not 0 <= self.tracking_error_rad < math.pi / 2:
            raise ValueError(
                f"safeguard.tracking_error_deg must be in [0, 90), "
                f"got {math.degrees(self.tracking_error_rad):g}"
            )
        if not 0 <= self.starboard_band_rad < math.pi / 2:
            raise ValueError(
                f"safeguard.starboard_band_deg must be in [0, 90), "
                f"got {math.degrees(self.starboard_band_rad):g}"
            )

    def side_offset(self, from_course: bool) -> float:
        """δ added to wᵀSζ before its sign in κ (:func:`~safeguard_nn.guidance.kappa.safeguard`):
        the tie band ``side_tolerance`` (ties to port, the paper's sgn(0) = 1), or with the
        side from the vessel's own course (``from_course``) and a starboard band β > 0,
        −sin β (:attr:`starboard_band_rad`). The one place of this rule."""
        if from_course and self.starboard_band_rad > 0:
            return -math.sin(self.starboard_band_rad)
        return self.side_tolerance

    @property
    def sigma_offset(self) -> float:
        """c = atanh(sin ē) of :attr:`tracking_error_rad`: σ = tanh(B / a + c), so σ = sin ē
        on every true boundary (:func:`~safeguard_nn.guidance.kappa.boundary_offset`)."""
        return boundary_offset(self.tracking_error_rad)


@dataclass(frozen=True)
class SafeGuidance:
    """Output of the safe guidance law (15) at one state; leading dims (..., S).

    Attributes:
        nominal: the LOS quantities (ε, z_Δ, κ̄, θ̇, ...).
        B: barrier value of the most critical obstacle [m] (with the guidance margin).
        z_o: unit direction from that obstacle's centre to the vehicle.
        sigma: σ(B, y) ∈ (−1, 1).
        course: safeguarded course z = κ(κ̄, z_o, σ) (unit vector).
        nominal_active: membership of 𝒩, eq. (19).
        threshold: the threshold s of κ: σ for static obstacles, σ plus the obstacle-velocity
            term for a moving one (:func:`~safeguard_nn.guidance.kappa.moving_threshold`).
        feasible: whether a course meets that threshold (always true for static obstacles).
    """

    nominal: NominalGuidance
    B: Tensor
    z_o: Tensor
    sigma: Tensor
    course: Tensor
    nominal_active: Tensor
    threshold: Tensor
    feasible: Tensor


def safe_guidance(
    path: Path,
    obstacles: Tensor | None,
    saturation: Saturation,
    params: GuidanceParameters,
    p: Tensor,
    theta: Tensor,
    v: Tensor,
    body_axis: Tensor | None,
    body_velocity: Tensor,
    obstacle_velocity: Tensor | None = None,
    clock: Tensor | None = None,
    obstacle_side: Tensor | None = None,
) -> SafeGuidance:
    """Evaluate the guidance law (15) for a batch of scenarios.

    Args:
        path: S reference paths.
        obstacles: (S, K, 3) rows (north, east, radius) [m], or None for pure path following.
        saturation: σ, called as ``saturation(B, y)``.
        params: Δ, μ and the guidance safety margin.
        p: NED position [m], (..., S, 2).
        theta: path parameter, (..., S).
        v: speed over ground [m/s], (..., S).
        body_axis: unit vector of the vehicle's body x-axis in NED (..., S, 2) used to express z_o
            in the body frame for y; None uses the nominal course κ̄ (the unicycle's "body").
        body_velocity: (ν₁, ν₂) [m/s], (..., S, 2).
        obstacle_velocity: (S, K, 2) constant obstacle velocities [m/s] (moving obstacles:
            the discs of ``obstacles`` are those at t = 0), or None (static).
        clock: the time t [s] (..., S) at which the discs are taken; needed with
            ``obstacle_velocity``.
        obstacle_side: (S, K) side of κ per obstacle for ``params.side == "colreg"`` (−1
            starboard, 0 none prescribed; :func:`safeguard_nn.guidance.colreg.required_side`).

    With ``params.side == "course"`` and a body axis, the evasion side comes from the course
    over ground R(ψ)(ν₁, ν₂) (:func:`course_direction`); without a body axis (the unicycle,
    whose course is the command) from κ̄, as in the paper. With ``params.tracking_error_rad``
    = ē > 0, σ is evaluated as tanh(B / a + atanh(sin ē)) (σ = sin ē at B = 0, for any a;
    :attr:`GuidanceParameters.sigma_offset`).
    """
    nom = nominal_guidance(path, p, theta, v, params.lookahead_m, params.mu)
    if obstacles is None:
        ones = torch.ones_like(theta)
        free = -torch.inf * ones
        return SafeGuidance(nom, free, nom.course, -ones, nom.course, ones > 0, -ones, ones > 0)
    if params.safety_margin_m:
        obstacles = torch.cat(
            (obstacles[..., :2], obstacles[..., 2:] + params.safety_margin_m), dim=-1
        )
    if obstacle_velocity is not None:
        if clock is None:
            raise ValueError("moving obstacles need the clock (the time t of each state)")
        obstacles = discs_at_clock(obstacles, obstacle_velocity, clock)
    B, z_o, idx = critical_obstacle(p, obstacles)
    axis = nom.course if body_axis is None else body_axis
    y = torch.cat((rotate_T(axis, z_o), body_velocity), dim=-1)
    w = None if obstacle_velocity is None else select_rows(obstacle_velocity, idx)
    if saturation.y_dim > 4:  # the moving-obstacle network: + w − ṗ in the frame of z_o
        rel = (0.0 if w is None else w) - rotate(axis, body_velocity)
        y = torch.cat((y, torch.stack((dot(z_o, rel), dot(S(z_o), rel)), dim=-1)), dim=-1)
    offset = params.sigma_offset
    if w is not None and _approach_floor(saturation):
        # a moving obstacle: the floor at the relative approach speed −z_oᵀ(ṗ − w), which the
        # paper's inputs y do not hold (the floor would see the vessel's own Ḃ only)
        approach = dot(z_o, w - rotate(axis, body_velocity))
        sigma = saturation(B, y, offset, approach)
    else:
        sigma = saturation(B, y, offset) if offset else saturation(B, y)
    filtering = params.velocity_obstacle and obstacle_velocity is not None
    from_course = params.side in ("course", "colreg")
    own = None  # the course over ground: the side's reference and the filter's starting course
    if body_axis is not None and (from_course or filtering):
        own = course_direction(rotate(body_axis, body_velocity), body_axis)
    side_ref = own if from_course else None
    rule = None
    if params.side == "colreg" and obstacle_side is not None:
        rule = select_rows(obstacle_side.unsqueeze(-1), idx).squeeze(-1)
    if w is None:
        threshold, feasible = sigma, torch.ones_like(sigma, dtype=torch.bool)
    else:
        threshold, feasible = moving_threshold(sigma, z_o, w, v, params.tracking_error_rad)
    side_offset = params.side_offset(side_ref is not None)
    course = safeguard(nom.course, z_o, threshold, side_offset, side_ref, rule)
    nominal = in_nominal_set(nom.course, z_o, threshold)
    if filtering:
        assert obstacle_velocity is not None  # filtering
        moving = safe_norm(obstacle_velocity) >= STATIC_SPEED_MPS
        kappa = course
        starboard = None  # a rule asks a starboard turn for some moving target: search it first
        if rule is not None and obstacle_side is not None:
            starboard = ((obstacle_side < 0) & moving).any(dim=-1)
        course, feasible = velocity_obstacle_filter(
            course, p, v, obstacles, obstacle_velocity, moving, own, params.turn, starboard
        )
        nominal = nominal & (dot(course, kappa) >= 1.0 - 1e-12)
    return SafeGuidance(nom, B, z_o, sigma, course, nominal, threshold, feasible)


def _approach_floor(saturation: Saturation) -> bool:
    """Whether σ has the approach floor (the only one that reads the approach speed)."""
    floor = getattr(saturation, "floor", None)
    return floor == "approach" and float(getattr(saturation, "a_min_time_s", 0.0)) > 0.0


def select_rows(rows: Tensor, index: Tensor) -> Tensor:
    """Row ``index`` of each scenario's table: rows (S, K, m), index (..., S) → (..., S, m).

    A ``torch.where`` chain over the K rows where
    :func:`~safeguard_nn.geometry.plane.where_chain` allows it (no indirect indexing, so a
    compiled right-hand side stays vectorisable, as in
    :func:`~safeguard_nn.guidance.kappa.critical_obstacle`), else ``gather`` (exports keep K
    free).
    """
    k, m = rows.shape[-2], rows.shape[-1]
    if k == 1:
        return rows[..., 0, :].expand(*index.shape, m)
    if where_chain(k, UNROLL_OBSTACLES):
        out = rows[..., 0, :].expand(*index.shape, m)
        for j in range(1, k):
            out = torch.where((index == j).unsqueeze(-1), rows[..., j, :], out)
        return out
    table = rows.expand(*index.shape, k, m)
    return torch.gather(table, -2, index[..., None, None].expand(*index.shape, 1, m)).squeeze(-2)


def guide_in_blocks(
    guide: Callable[[Tensor], SafeGuidance], xs: Tensor, rows: int = BLOCK_ROWS
) -> SafeGuidance:
    """``guide(xs)`` for states xs (N, S, n), evaluated over blocks of output times.

    The same numbers as one call to rounding (every quantity is per state; bitwise only where
    the kernels do not depend on the batch size, e.g. not float32 matrix products), but on
    blocks of about ``rows`` states: on a long horizon × many scenarios one call would build
    every intermediate (e.g. a (N·S, 30) network activation) at once, which is memory-bound
    and costs gigabytes.
    Blocks are used only when no gradient is being recorded (``torch.no_grad()``, or neither xs
    nor the guide's module parameters require grad): a recorded graph keeps every block's
    intermediates anyway. Otherwise, and when one block holds everything, it is one call.
    """
    if xs.dim() < 3:
        return guide(xs)
    per_block = max(1, rows // max(1, xs.shape[1]))  # output times per block
    recording = torch.is_grad_enabled() and (xs.requires_grad or _any_requires_grad(guide))
    if recording or xs.shape[0] <= per_block:
        return guide(xs)
    return _cat([guide(block) for block in xs.split(per_block)])


def _any_requires_grad(guide: Callable[[Tensor], SafeGuidance]) -> bool:
    owner = getattr(guide, "__self__", None)
    if isinstance(owner, torch.nn.Module):
        return any(p.requires_grad for p in owner.parameters())
    return True  # unknown callable: do not risk splitting a recorded graph


def _cat(parts: list[_D]) -> _D:
    """Concatenate dataclasses of tensors (nested) along dim 0."""
    first = parts[0]
    values = {
        f.name: (
            torch.cat([getattr(p, f.name) for p in parts])
            if isinstance(getattr(first, f.name), Tensor)
            else _cat([getattr(p, f.name) for p in parts])
        )
        for f in fields(first)  # type: ignore[arg-type]
    }
    return type(first)(**values)
