"""The observation vector of the encounter environments: layout, bounds and computation.

One float32 vector per encounter, in this order (SI units; "vehicle frame": x-axis along the
heading ψ, for the unicycle its course; "path frame": x-axis along the path tangent τ(θ); a
direction "in a frame" is its (cos, sin) of the angle from that frame's x-axis, positive to
starboard as every NED angle):

- 0 ``cross_track_m`` [m]: ε₂ of eq. (5), the cross-track error (> 0: starboard of the path);
- 1 ``along_track_m`` [m]: ε₁ of eq. (5), the along-track error;
- 2, 3 ``course_path_cos/sin``: the course over ground χ in the path frame, cos and
  sin(χ − χ_p);
- 4, 5 ``los_vehicle_cos/sin``: the LOS course κ̄ of eq. (6) in the vehicle frame;
- 6 ``barrier_m`` [m]: B = r − |p − p_o| of the critical obstacle, eq. (12) (the guidance
  radius, i.e. with ``guidance.safety_margin_m``; the largest B over the obstacles);
- 7, 8 ``z_o_vehicle_cos/sin``: z_o of eq. (16) (obstacle centre → vehicle) in the vehicle
  frame;
- 9, 10 ``w_o_vehicle_along/across_mps`` [m/s]: the critical obstacle's velocity in the vehicle
  frame (0 for static obstacles);
- unicycle: 11 ``speed_mps`` [m/s], its speed over ground v;
- Otter: 11 ``u_mps``, 12 ``v_mps`` [m/s], 13 ``r_radps`` [rad/s]: surge, sway and yaw rate
  (body frame).

Every entry is clipped to the bounds of :func:`observation_bounds` (distances ±1000 m,
velocities ±20 m/s, the yaw rate ±10 rad/s, direction components ±1), so that the observation
always lies in its Box.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from safeguard_nn.common.device import HOST
from safeguard_nn.geometry.plane import rotate_T

__all__ = [
    "DISTANCE_BOUND_M",
    "NAMES",
    "RATE_BOUND_RADPS",
    "SPEED_BOUND_MPS",
    "observation_bounds",
    "observation_names",
    "observation_vector",
]

#: Bound of the distances in the observation (ε₁, ε₂, B) [m].
DISTANCE_BOUND_M = 1000.0
#: Bound of the speeds and velocity components [m/s].
SPEED_BOUND_MPS = 20.0
#: Bound of the Otter's yaw rate [rad/s].
RATE_BOUND_RADPS = 10.0

#: The common part of the layout (indices 0–10).
NAMES = (
    "cross_track_m",
    "along_track_m",
    "course_path_cos",
    "course_path_sin",
    "los_vehicle_cos",
    "los_vehicle_sin",
    "barrier_m",
    "z_o_vehicle_cos",
    "z_o_vehicle_sin",
    "w_o_vehicle_along_mps",
    "w_o_vehicle_across_mps",
)
_VELOCITIES = {"unicycle": ("speed_mps",), "otter": ("u_mps", "v_mps", "r_radps")}


def observation_names(vehicle: str) -> tuple[str, ...]:
    """The names of the observation's entries, in order."""
    return (*NAMES, *_VELOCITIES[vehicle])


def observation_bounds(vehicle: str) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 bounds of the observation Box."""
    high = [DISTANCE_BOUND_M, DISTANCE_BOUND_M, 1, 1, 1, 1, DISTANCE_BOUND_M, 1, 1]
    high += [SPEED_BOUND_MPS] * 2
    low = [-h for h in high]
    if vehicle == "unicycle":
        low, high = [*low, 0.0], [*high, SPEED_BOUND_MPS]
    else:
        low += [-SPEED_BOUND_MPS, -SPEED_BOUND_MPS, -RATE_BOUND_RADPS]
        high += [SPEED_BOUND_MPS, SPEED_BOUND_MPS, RATE_BOUND_RADPS]
    return np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32)


def observation_vector(
    eps: Tensor,
    tau: Tensor,
    course: Tensor,
    axis: Tensor,
    nominal_course: Tensor,
    barrier: Tensor,
    z_o: Tensor,
    obstacle_velocity: Tensor,
    velocities: Tensor,
    bounds: tuple[np.ndarray, np.ndarray],
) -> np.ndarray:
    """The observations (S, d) float32 of S encounters, clipped to ``bounds``.

    Args:
        eps: (S, 2) ε [m]; tau: (S, 2) path tangent τ(θ); course: (S, 2) unit course over
        ground; axis: (S, 2) unit heading (the vehicle frame); nominal_course: (S, 2) κ̄;
        barrier: (S,) B [m]; z_o: (S, 2); obstacle_velocity: (S, 2) [m/s] (NED);
        velocities: (S, m) the vehicle's velocities; bounds: :func:`observation_bounds`.
    """
    parts = [
        eps[..., 1:2],
        eps[..., 0:1],
        rotate_T(tau, course),
        rotate_T(axis, nominal_course),
        barrier.unsqueeze(-1),
        rotate_T(axis, z_o),
        rotate_T(axis, obstacle_velocity),
        velocities,
    ]
    out = torch.cat(parts, dim=-1).detach().to(HOST, torch.float64).numpy()
    return np.clip(out, bounds[0], bounds[1]).astype(np.float32)
