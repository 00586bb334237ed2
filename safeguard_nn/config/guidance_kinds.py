"""The ``guidance`` group as typed data: what turns the path and the obstacles into a course.

- :class:`GuidanceConfig` (``guidance=default``): LOS guidance, eqs. (5)–(9), with the safeguard
  κ (eq. 14; its side rule and floor are the ``safeguard`` group's) and σ, the paper's law (15).
- :class:`SbMpcGuidanceConfig` (``guidance=sbmpc``): the same LOS law without κ, and a
  simulation-based MPC baseline (Johansen, Perez & Cristofaro 2016) that adds a course offset
  and a speed factor chosen every decision period (:mod:`safeguard_nn.guidance.sbmpc`,
  docs/sbmpc.md). The ``saturation`` and ``safeguard`` groups are then unused.

Registered as ``guidance/<kind>_schema``; each checks its values when it is built. Angles at
this edge are in degrees (keys ``*_deg``); the assembly converts them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

from safeguard_nn.config.checks import non_negative, positive
from safeguard_nn.errors import ConfigError
from safeguard_nn.guidance.sbmpc import SbMpcParameters

__all__ = ["GuidanceConfig", "SbMpcGuidanceConfig"]

_SBMPC = SbMpcParameters()


@dataclass
class GuidanceConfig:
    """LOS guidance, eqs. (5)–(9), the guidance-only obstacle margin and κ's tie band (the
    side rule itself is the safeguard's, ``safeguard.side``)."""

    KIND: ClassVar[str] = "default"

    lookahead_m: float = 20.0  # Δ [m]
    mu: float = 0.5  # μ [1/s]
    safety_margin_m: float = 0.0  # added to obstacle radii for guidance only [m]
    side_tolerance: float = 1e-4  # tie band of the evasion side in kappa, eq. (14) [-]

    def __post_init__(self) -> None:
        positive(self.lookahead_m, "guidance.lookahead_m")
        non_negative(self.mu, "guidance.mu")
        non_negative(self.safety_margin_m, "guidance.safety_margin_m")
        if non_negative(self.side_tolerance, "guidance.side_tolerance") >= 1:
            raise ConfigError(f"guidance.side_tolerance must be < 1, got {self.side_tolerance}")


def _offsets_deg() -> list[float]:
    return [round(math.degrees(c), 9) for c in sorted(_SBMPC.course_offsets_rad)]


@dataclass
class SbMpcGuidanceConfig(GuidanceConfig):
    """SB-MPC on top of the LOS law (module docstring; the cost in
    :mod:`safeguard_nn.guidance.sbmpc`)."""

    KIND: ClassVar[str] = "sbmpc"

    course_offsets_deg: list[float] = field(default_factory=_offsets_deg)  # χ_ca [deg]
    speed_factors: list[float] = field(default_factory=lambda: list(_SBMPC.speed_factors))
    decision_period_s: float = _SBMPC.decision_period_s
    horizon_s: float = _SBMPC.horizon_s
    prediction_step_s: float = _SBMPC.prediction_step_s
    safe_margin_m: float = _SBMPC.safe_margin_m
    close_margin_m: float = _SBMPC.close_margin_m
    exponent_p: float = _SBMPC.exponent_p
    exponent_q: float = _SBMPC.exponent_q
    k_coll: float = _SBMPC.k_coll
    kappa: float = _SBMPC.kappa
    k_p: float = _SBMPC.k_p
    k_chi: float = _SBMPC.k_chi
    k_dp: float = _SBMPC.k_dp
    k_dchi_starboard: float = _SBMPC.k_dchi_starboard
    k_dchi_port: float = _SBMPC.k_dchi_port

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            self.parameters()
        except ValueError as err:
            raise ConfigError(f"guidance (sbmpc): {err}") from err

    def parameters(self) -> SbMpcParameters:
        """The controller's tuning in SI units (the one conversion of the degree keys)."""
        values = {
            f.name: getattr(self, f.name)
            for f in fields(SbMpcParameters)
            if f.name not in ("course_offsets_rad", "speed_factors")
        }
        return SbMpcParameters(
            course_offsets_rad=tuple(math.radians(float(c)) for c in self.course_offsets_deg),
            speed_factors=tuple(float(p) for p in self.speed_factors),
            **{k: float(v) for k, v in values.items()},
        )
