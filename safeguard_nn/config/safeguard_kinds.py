"""The ``safeguard`` group as typed data: how κ (eq. 14) keeps the vessel out of the discs.

- :class:`PaperSafeguardConfig` (``safeguard=paper``, the unicycle's default
  ``safeguard=unicycle``): eq. (14) as the paper states it — the evasion side from the nominal
  course, a_φ ∈ (0, a_max) with no slope floor and the clamped logistic output map; Theorem 2
  holds for the unicycle for any weights. ``discrete_guarantee`` (on in ``safeguard=unicycle``,
  off in ``safeguard=paper``) enlarges the discs by the rk4 step's margin so that no *step*
  enters either (docs/safety.md).
- :class:`OtterSafeguardConfig` (``safeguard=otter``, the Otter's default; ``otter_speed``):
  the side from the vessel's own course with a starboard band at head-on, σ = sin ē on the
  boundary for a course-tracking error up to ē (Proposition 1) and a slope floor a ≥ T_a·(U
  or max(Ḃ, 0)) that the autopilot can follow (docs/otter_safety.md).

Registered as ``safeguard/<kind>_schema``; each checks its values when it is built. The
assembly (:mod:`safeguard_nn.assembly.build`) turns the kind into the guidance parameters and
the saturation's floor (:func:`safeguard_floor`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from omegaconf import MISSING

from safeguard_nn.config.checks import choice, kind_of, non_negative, number
from safeguard_nn.errors import ConfigError
from safeguard_nn.guidance.law import SIDES
from safeguard_nn.saturation.laws import FLOORS, OUTPUTS

__all__ = [
    "SAFEGUARDS",
    "OtterSafeguardConfig",
    "PaperSafeguardConfig",
    "SafeguardConfig",
    "SlopeFloor",
    "safeguard_floor",
    "safeguard_kinds",
]

#: The ``safeguard.kind`` values.
SAFEGUARDS = ("paper", "otter")


@dataclass
class SafeguardConfig:
    """What every safeguard has: its kind and the rule for the evasion side of κ."""

    KIND: ClassVar[str] = ""

    kind: str = MISSING  # the kind (choose it with safeguard=NAME)
    # the evasion side from: nominal (alias sgn; the paper, sgn of kappa_bar) | course (the
    # vessel's course over ground) | colreg (COLREG Rules 13-15 for moving obstacles)
    side: str = "nominal"
    # moving obstacles: kappa's course where its straight line clears every moving target for
    # good, else the nearest course that does (guidance.velocity_obstacle; issue 31)
    velocity_obstacle: bool = False

    def __post_init__(self) -> None:
        kind_of(self.kind, "safeguard.kind", self.KIND, SAFEGUARDS, "safeguard")
        choice(self.side, "safeguard.side", (*SIDES, "sgn"))


@dataclass
class PaperSafeguardConfig(SafeguardConfig):
    """``safeguard=paper``: eq. (14) with σ_φ of eq. (21), a_φ ∈ (0, a_max)."""

    KIND: ClassVar[str] = "paper"
    kind: str = "paper"
    # the unicycle: the safeguard on discs enlarged by the rk4 step's margin, so that no step
    # enters a true disc for any weights (docs/safety.md); applied where that holds (rk4 with a
    # fixed step, static discs: assembly.build.discrete_step), elsewhere the continuous law
    discrete_guarantee: bool = False


@dataclass
class OtterSafeguardConfig(SafeguardConfig):
    """``safeguard=otter`` (``otter_speed``: the issue-17 floor): the Otter safeguard of
    docs/otter_safety.md."""

    KIND: ClassVar[str] = "otter"
    kind: str = "otter"
    side: str = "course"
    tracking_error_deg: float = 30.0  # course-error bound ē the margin is sized for [deg]
    # the side from the course turns to port only beyond this angle from head-on, to starboard
    # within it (0: the tie band guidance.side_tolerance), GuidanceParameters.starboard_band_rad
    starboard_band_deg: float = 1.0
    # the slope floor a_lo(y): speed (T_a·U, issue 17) | approach (T_a·max(Bdot, 0), at least
    # 0.3 m)
    floor: str = "approach"
    # rate T_a [s] of the floor; null: derived from the autopilot and ē (ramp lag / ē)
    a_min_time_s: float | None = None
    # how a network's output maps onto (a_lo, a_max): algebraic (its gradient decays only
    # algebraically) | logistic (the paper's, clamped); a tanh has no network and ignores it
    output: str = "algebraic"
    velocity_obstacle: bool = True  # the Otter's default since issue 31 (the turn model below)
    # the velocity-obstacle filter's model of how the vessel reaches a course (a course is
    # clear when that manoeuvre is): straight for turn_delay_s, then a turn at turn_rate_deg_s
    turn_rate_deg_s: float = 15.0
    turn_delay_s: float = 0.5
    # and added to every target's radius there, for what the vessel's tracking does not follow
    turn_margin_m: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        for key in ("tracking_error_deg", "starboard_band_deg"):
            if not 0 <= number(getattr(self, key), f"safeguard.{key}") < 90:
                raise ConfigError(f"safeguard.{key} must be in [0, 90), got {getattr(self, key)}")
        if not number(self.turn_rate_deg_s, "safeguard.turn_rate_deg_s") > 0:
            raise ConfigError(f"safeguard.turn_rate_deg_s must be > 0, got {self.turn_rate_deg_s}")
        non_negative(self.turn_delay_s, "safeguard.turn_delay_s")
        non_negative(self.turn_margin_m, "safeguard.turn_margin_m")
        choice(self.floor, "safeguard.floor", FLOORS)
        if self.a_min_time_s is not None:
            non_negative(self.a_min_time_s, "safeguard.a_min_time_s")
        choice(self.output, "safeguard.output", OUTPUTS)


@dataclass(frozen=True)
class SlopeFloor:
    """The saturation's side of a safeguard: the floor a_lo(y) and the network's output map.

    ``a_min_time_s`` None: derived from the autopilot (the assembly's ``a_min_time``)."""

    a_min_time_s: float | None
    floor: str
    output: str


def safeguard_floor(safeguard: SafeguardConfig) -> SlopeFloor:
    """The floor a safeguard puts under a_φ: the paper's none (T_a = 0, the logistic map)."""
    if isinstance(safeguard, OtterSafeguardConfig):
        return SlopeFloor(safeguard.a_min_time_s, safeguard.floor, safeguard.output)
    return SlopeFloor(0.0, "speed", "logistic")


def safeguard_kinds() -> tuple[type[SafeguardConfig], ...]:
    """Every safeguard kind's class (``safeguard/<KIND>_schema``)."""
    return (PaperSafeguardConfig, OtterSafeguardConfig)
