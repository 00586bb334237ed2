"""The result object of a closed-loop simulation."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields

import torch
from torch import Tensor

from safeguard_nn.geometry.plane import ssa

__all__ = ["Trajectory", "central_rate"]


@dataclass
class Trajectory:
    """A batch of simulated closed-loop trajectories, time first: shapes (N, S, ...).

    N output times, S scenarios. Planar vectors are NED (north, east); angles in rad.

    Attributes:
        t: output times [s], (N,).
        x: full ODE states, (N, S, n_x) (layout given by the closed loop's state class).
        p: NED position [m], (N, S, 2).
        theta: path parameter θ, (N, S).
        course_cmd: safeguarded course command z = κ(κ̄, z_o, σ), unit vectors (N, S, 2).
        nominal_course: nominal LOS course κ̄, unit vectors (N, S, 2).
        B: barrier of the most critical obstacle [m] (guidance radius, incl. margin), (N, S).
        sigma: σ(B, y), (N, S).
        nominal: membership of 𝒩 (eq. 19), bool (N, S).
        eps: (along-track, cross-track) error ε [m], (N, S, 2).
        course: actual course over ground [rad], (N, S).
        heading: heading ψ [rad] (equal to ``course`` for the unicycle), (N, S).
        turn_rate: yaw rate ω [rad/s] for the Otter; for the unicycle the course rate (central
            differences of ``course`` over the output grid), (N, S).
        speed: speed over ground [m/s], (N, S).
        inputs: control inputs, e.g. (u1 [N], u6 [N·m]) for the Otter; None for the unicycle.
        diagnostics: any further named quantities, each (N, S, ...).
    """

    t: Tensor
    x: Tensor
    p: Tensor
    theta: Tensor
    course_cmd: Tensor
    nominal_course: Tensor
    B: Tensor
    sigma: Tensor
    nominal: Tensor
    eps: Tensor
    course: Tensor
    heading: Tensor
    turn_rate: Tensor
    speed: Tensor
    inputs: Tensor | None = None
    diagnostics: dict[str, Tensor] = field(default_factory=dict)

    @property
    def num_scenarios(self) -> int:
        """Number of scenarios S."""
        return int(self.x.shape[1])

    def detach(self) -> Trajectory:
        """A copy with every tensor detached from the autograd graph."""
        return self._map(Tensor.detach)

    def to(self, device: torch.device | str) -> Trajectory:
        """A copy with every tensor on ``device`` (e.g. the host, for NumPy: docs/scaling.md)."""
        return self._map(lambda t: t.to(device))

    def _map(self, fn: Callable[[Tensor], Tensor]) -> Trajectory:
        out: dict[str, object] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, Tensor):
                out[f.name] = fn(v)
            elif isinstance(v, dict):
                out[f.name] = {k: fn(t) for k, t in v.items()}
            else:
                out[f.name] = v
        return Trajectory(**out)  # type: ignore[arg-type]


def central_rate(t: Tensor, angle_rad: Tensor) -> Tensor:
    """Rate of an angle sampled at times ``t`` (N,), (N, S): wrapped central differences."""
    if t.shape[0] < 2:
        return torch.zeros_like(angle_rad)
    d = ssa(angle_rad[1:] - angle_rad[:-1]) / (t[1:] - t[:-1]).unsqueeze(-1)
    first, last = d[:1], d[-1:]
    mid = 0.5 * (d[1:] + d[:-1])
    return torch.cat((first, mid, last), dim=0)
