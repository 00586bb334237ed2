"""The counter-example of docs/gym.md: κ applied once per control step and then held.

:class:`~safeguard_nn.gym.safety.SafetyFilter` applies κ (eq. 14) at every rk4 stage.
:func:`held_filter` is what a wrapper that only sees actions could do instead: at each control
step's first state, from the observation and the info, it turns the policy's offset δ into the
course z = R(δ)κ̄, applies κ(z, z_o, σ(B)) **once** and commands the result as an absolute course
(``action="course"``, unfiltered env) held for the whole interval. It is for comparison only
(``python -m safeguard_nn.gym.rollout held=true``): it enters obstacles where the filter does not.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from safeguard_nn.geometry.plane import angle, rotate, unit
from safeguard_nn.guidance.kappa import safeguard
from safeguard_nn.saturation.laws import Saturation

__all__ = ["held_filter"]


def _direction(frame: torch.Tensor, components: torch.Tensor) -> torch.Tensor:
    v = rotate(frame, components)
    return v / v.norm(dim=-1, keepdim=True).clamp(min=1e-12)


def held_filter(
    offsets: Callable[[np.ndarray], np.ndarray],
    saturation: Saturation,
    max_offset_rad: float = math.pi / 2,
    side_tolerance: float = 1e-4,
) -> Callable[[np.ndarray, dict[str, Any]], np.ndarray]:
    """A policy ``(obs, info) -> course actions`` for a unicycle env with ``action="course"``.

    Args:
        offsets: the policy whose actions a ∈ [−1, 1] are offsets δ = a·``max_offset_rad`` to
            the LOS course (e.g. :func:`~safeguard_nn.gym.rollout.uniform_policy`).
        saturation: σ of the once-per-step κ (called as ``saturation(B, None)``).
        max_offset_rad: the offset scale of ``offsets``.
        side_tolerance: the tie band of κ's side.
    """

    def policy(obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        a = offsets(obs)
        o = torch.as_tensor(obs, dtype=torch.float64)
        heading = unit(torch.as_tensor(info["heading_rad"], dtype=torch.float64))
        los = _direction(heading, o[:, 4:6])  # κ̄ from the vehicle frame to NED
        z_o = _direction(heading, o[:, 7:9])
        delta = torch.as_tensor(a[:, 0], dtype=torch.float64) * max_offset_rad
        z = rotate(unit(delta), los)
        with torch.no_grad():
            s = saturation(torch.as_tensor(info["B"], dtype=torch.float64), None)
            course = safeguard(z, z_o, s, side_tolerance)
        return (angle(course) / math.pi).numpy().astype(np.float32).reshape(-1, 1)

    return policy
