"""Guidance: LOS law with path-parameter update (eqs. 5–9) and the safeguard (eqs. 12–19)."""

from safeguard_nn.guidance.kappa import (
    barrier,
    critical_obstacle,
    in_nominal_set,
    obstacle_direction,
    safeguard,
)
from safeguard_nn.guidance.law import GuidanceParameters, SafeGuidance, safe_guidance
from safeguard_nn.guidance.los import (
    NominalGuidance,
    los_course,
    los_vector,
    nominal_guidance,
    path_errors,
    path_speed,
    theta_rate,
)

__all__ = [
    "GuidanceParameters",
    "NominalGuidance",
    "SafeGuidance",
    "barrier",
    "critical_obstacle",
    "in_nominal_set",
    "los_course",
    "los_vector",
    "nominal_guidance",
    "obstacle_direction",
    "path_errors",
    "path_speed",
    "safe_guidance",
    "safeguard",
    "theta_rate",
]
