"""The whole guidance law (15) as one tensor function, for export to ONNX and TorchScript.

:class:`GuidanceFunction` wraps :func:`safeguard_nn.guidance.law.safe_guidance` (LOS (5)–(9),
θ update (9), barrier (12), safeguard κ (14), saturation σ (20)/(21)) so that it takes and
returns plain tensors: it is the *same* library code, traced, not a re-implementation. The only
op added is :func:`atan2`, which turns the commanded course vector into an angle with ops that
onnxruntime evaluates in double precision (its ``Atan`` kernel exists for float32 only).

Inputs and outputs (B scenarios/vehicles, P path pieces, K obstacles; all float64):

======================  =========  ======================================================
name                    shape      meaning
======================  =========  ======================================================
``position``            (B, 2)     NED position (north, east) [m]
``heading``             (B,)       heading ψ (yaw of the body x-axis) [rad], North → East
``body_velocity``       (B, 2)     (ν₁, ν₂) = (surge u, sway v) in the body frame [m/s]
``speed``               (B,)       speed over ground |ṗ| [m/s] (the v of eq. 8)
``theta``               (B,)       path parameter θ = arc length along the path [m]
``path``                (B, P, 5)  piece table, rows (start θ [m], north [m], east [m],
                                   course [rad], curvature [1/m]); see :func:`path_table`
``obstacles``           (B, K, 3)  discs (north [m], east [m], radius [m]), K ≥ 1
``obstacle_velocity``   (B, K, 2)  only with ``moving``: each disc's NED velocity [m/s]; the
                                   discs are those at the current time (the moving-obstacle
                                   law, docs/moving_obstacles.md, with its clock at 0)
``course`` (out)        (B,)       commanded course χ_d ∈ [−π, π] [rad], North → East
``theta_dot`` (out)     (B,)       path-parameter rate θ̇ [m/s], eq. (9)
``barrier`` (out)       (B,)       B of the most critical obstacle [m] (> 0: inside)
``sigma`` (out)         (B,)       σ(B, y) ∈ (−1, 1)
======================  =========  ======================================================
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from safeguard_nn.geometry.paths import Path
from safeguard_nn.geometry.plane import unit
from safeguard_nn.guidance.law import GuidanceParameters, safe_guidance
from safeguard_nn.saturation.laws import Saturation

__all__ = [
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "PATH_COLUMNS",
    "GuidanceFunction",
    "atan2",
    "example_inputs",
    "input_names",
    "path_from_table",
    "path_table",
]

INPUT_NAMES = ("position", "heading", "body_velocity", "speed", "theta", "path", "obstacles")
#: The extra input of a moving-obstacle export (:class:`GuidanceFunction` with ``moving``).
MOVING_INPUT = "obstacle_velocity"


def input_names(moving: bool) -> tuple[str, ...]:
    """The exported function's inputs: :data:`INPUT_NAMES` (+ :data:`MOVING_INPUT`)."""
    return (*INPUT_NAMES, MOVING_INPUT) if moving else INPUT_NAMES


OUTPUT_NAMES = ("course", "theta_dot", "barrier", "sigma")
#: columns of one row of the path piece table
PATH_COLUMNS = ("start_m", "north_m", "east_m", "course_rad", "curvature_per_m")

# atan(t) = 2 atan(t / (1 + √(1 + t²))): three halvings take t ∈ [0, 1] to [0, tan(π/32)],
# where the Taylor series to t¹⁹ has a remainder < t²¹/21 < 1e-22.
_HALVINGS = 3
_TERMS = 10


def atan2(y: Tensor, x: Tensor) -> Tensor:
    """Four-quadrant arctangent from +, ×, ÷, √ and comparisons only [rad], in [−π, π].

    Agrees with :func:`torch.atan2` to a few ulp (≈ 1e-15 rad in float64) except on the branch
    cut: for y = −0, x < 0 it returns +π where :func:`torch.atan2` returns −π (the same course).
    atan2(0, 0) = 0. Used because onnxruntime has no float64 ``Atan`` kernel.

    Args:
        y: East component (any shape).
        x: North component (same shape).
    """
    ax, ay = x.abs(), y.abs()
    hi = torch.maximum(ax, ay)
    lo = torch.minimum(ax, ay)
    pos = hi > 0
    t = torch.where(pos, lo / torch.where(pos, hi, torch.ones_like(hi)), torch.zeros_like(hi))
    for _ in range(_HALVINGS):
        t = t / (1.0 + torch.sqrt(1.0 + t * t))
    t2 = t * t
    acc = torch.zeros_like(t)
    for n in reversed(range(_TERMS)):
        acc = (-1.0) ** n / (2 * n + 1) + t2 * acc
    r = (2.0**_HALVINGS) * t * acc
    r = torch.where(ay > ax, 0.5 * math.pi - r, r)
    r = torch.where(x < 0, math.pi - r, r)
    return torch.where(y < 0, -r, r)


def path_table(path: Path) -> Tensor:
    """The piece table (S, P, 5) of a library :class:`~safeguard_nn.geometry.paths.Path` (any kind).

    Columns :data:`PATH_COLUMNS`: arc length θ [m] where the piece starts (ascending; +∞ for
    padding rows), the NED start point [m], the tangent's course there [rad] and the signed
    curvature [1/m] (0: straight; +1/r: clockwise on a north-up chart, a starboard turn). The
    first piece also covers θ below its start, the last one θ beyond.
    """
    return torch.cat(
        (
            path.start.unsqueeze(-1),
            path.origin,
            path.heading.unsqueeze(-1),
            path.curvature.unsqueeze(-1),
        ),
        dim=-1,
    )


def path_from_table(table: Tensor) -> Path:
    """Inverse of :func:`path_table`: a :class:`~safeguard_nn.geometry.paths.Path` from (S, P, 5)
    rows."""
    return Path(table[..., 0], table[..., 1:3], table[..., 3], table[..., 4])


class GuidanceFunction(nn.Module):
    """Safe guidance law (15) from plain tensors to (course, θ̇, B, σ); see the module docstring.

    Args:
        saturation: σ of the safeguard (its weights are baked into the export).
        params: Δ, μ and the guidance safety margin (baked into the export as constants).
        moving: take the obstacles' velocities as an eighth input (the moving-obstacle law;
            a network with ``saturation.inputs=moving`` needs it).
    """

    def __init__(
        self, saturation: Saturation, params: GuidanceParameters, moving: bool = False
    ) -> None:
        super().__init__()
        self.saturation = saturation
        self.params = params
        self.moving = bool(moving)

    def forward(
        self,
        position: Tensor,
        heading: Tensor,
        body_velocity: Tensor,
        speed: Tensor,
        theta: Tensor,
        path: Tensor,
        obstacles: Tensor,
        obstacle_velocity: Tensor | None = None,
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Evaluate the law; argument shapes and units as in the module docstring.

        Returns:
            ``(course [rad], theta_dot [m/s], barrier [m], sigma [-])``, each of shape (B,).
        """
        if self.moving and obstacle_velocity is None:
            raise ValueError("a moving-obstacle GuidanceFunction needs obstacle_velocity")
        clock = torch.zeros_like(speed) if self.moving else None
        g = safe_guidance(
            path_from_table(path),
            obstacles,
            self.saturation,
            self.params,
            position,
            theta,
            speed,
            unit(heading),
            body_velocity,
            obstacle_velocity if self.moving else None,
            clock,
        )
        course = atan2(g.course[..., 1], g.course[..., 0])
        return course, g.nominal.theta_dot, g.B, g.sigma


def example_inputs(
    batch: int = 4,
    pieces: int = 3,
    obstacles: int = 2,
    dtype: torch.dtype = torch.float64,
    moving: bool = False,
) -> tuple[Tensor, ...]:
    """Deterministic example inputs of the given sizes (for tracing; not a test set)."""
    gen = torch.Generator().manual_seed(0)

    def rnd(*shape: int) -> Tensor:
        return torch.randn(*shape, generator=gen, dtype=dtype)

    starts = 10.0 * torch.arange(pieces, dtype=dtype).expand(batch, pieces)
    table = torch.cat((starts.unsqueeze(-1), 10.0 * rnd(batch, pieces, 4)), dim=-1)
    table[..., 4] *= 0.01
    obs = torch.cat((10.0 * rnd(batch, obstacles, 2), 5.0 + rnd(batch, obstacles, 1).abs()), -1)
    args = (
        10.0 * rnd(batch, 2),
        rnd(batch),
        rnd(batch, 2),
        rnd(batch).abs(),
        10.0 * rnd(batch),
        table,
        obs,
    )
    return (*args, 0.5 * rnd(batch, obstacles, 2)) if moving else args
