"""The ``vehicle`` group as typed data: :class:`OtterConfig` (``vehicle=otter``, eq. 23) and
:class:`UnicycleConfig` (``vehicle=unicycle``, eq. 1), each with only its own fields.

Registered as ``vehicle/<name>_schema``; each checks its values when it is built. The Otter's
plant parameters and propellers are resolved and checked here once
(:meth:`OtterConfig.otter_parameters`, :meth:`OtterConfig.propeller_parameters`), and
:mod:`safeguard_nn.assembly.otter` builds the plant, autopilot and actuators from them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from omegaconf import MISSING

from safeguard_nn.config.checks import choice, finite_leaves, kind_of, non_negative, positive
from safeguard_nn.errors import ConfigError
from safeguard_nn.vehicles.otter.actuators import ACTUATORS
from safeguard_nn.vehicles.otter.allocation import ALLOCATIONS
from safeguard_nn.vehicles.otter.parameters import OtterParameters
from safeguard_nn.vehicles.otter.propellers import PropellerParameters, Propellers

__all__ = [
    "VEHICLES",
    "AutopilotConfig",
    "OtterConfig",
    "PropellerConfig",
    "UnicycleConfig",
    "VehicleConfig",
]

#: The ``vehicle.name`` values.
VEHICLES = ("otter", "unicycle")


@dataclass
class AutopilotConfig:
    """Course autopilot (Otter only); null values keep the tuned defaults of
    :class:`safeguard_nn.vehicles.otter.autopilot.CourseAutopilot`."""

    omega_n: float = 3.0  # pole-placement natural frequency [rad/s] (used when kp/ki/kd null)
    zeta: float = 1.0  # pole-placement relative damping [-]
    munk_gain: float = 1.0  # fraction of the Munk yaw moment cancelled [-]
    kp: float | None = None  # proportional gain [N·m/rad]
    ki: float | None = None  # integral gain [N·m/(rad·s)]
    kd: float | None = None  # derivative gain on the yaw rate [N·m·s/rad]
    u6_max: float | None = None  # yaw-moment limit [N·m]

    def __post_init__(self) -> None:
        positive(self.omega_n, "vehicle.autopilot.omega_n")
        positive(self.zeta, "vehicle.autopilot.zeta")
        non_negative(self.munk_gain, "vehicle.autopilot.munk_gain")
        if self.kp is not None:
            positive(self.kp, "vehicle.autopilot.kp")
        for gain in ("ki", "kd"):
            if getattr(self, gain) is not None:
                non_negative(getattr(self, gain), f"vehicle.autopilot.{gain}")
        if self.u6_max is not None:
            positive(self.u6_max, "vehicle.autopilot.u6_max")


@dataclass
class PropellerConfig:
    """``vehicle.actuators=propellers`` (Otter): the two propellers and the allocation
    (docs/propellers.md); defaults = Fossen's ``otter.py``."""

    # null: Fossen's values (PropellerParameters): 0.1 s, 0.01108 and 0.006445 N·s²/rad²
    T_n: float | None = None  # shaft-speed time constant [s]
    k_pos: float | None = None  # forward thrust coefficient, T = k_pos n|n| [N·s²/rad²]
    k_neg: float | None = None  # reverse thrust coefficient [N·s²/rad²]
    n_max: float | None = None  # [rad/s]; null: √(½ bollard_pull_fwd g / k_pos) = 103.9
    n_min: float | None = None  # [rad/s]; null: −√(½ bollard_pull_rev g / k_neg) = −101.7
    l1: float | None = None  # port propeller's body y [m]; null: −pontoon_y
    l2: float | None = None  # starboard propeller's body y [m]; null: +pontoon_y
    allocation: str = "yaw_first"  # yaw_first | surge_first | pvs
    thrust_blend_newtons: float = 1.0  # ε of the smooth √ near zero thrust [N] (0: exact)

    def __post_init__(self) -> None:
        choice(self.allocation, "vehicle.propellers.allocation", ALLOCATIONS)
        non_negative(self.thrust_blend_newtons, "vehicle.propellers.thrust_blend_newtons")

    def parameters(self) -> PropellerParameters:
        """The :class:`PropellerParameters` of the given (non-null) fields."""
        keys = ("T_n", "k_pos", "k_neg", "n_max", "n_min", "l1", "l2")
        given = {k: getattr(self, k) for k in keys}
        try:
            return PropellerParameters.from_dict({k: x for k, x in given.items() if x is not None})
        except ValueError as err:
            raise ConfigError(f"vehicle.propellers: {err}") from err


@dataclass
class VehicleConfig:
    """What every vehicle kind has: its name and its default rk4 step."""

    KIND: ClassVar[str] = ""

    name: str = MISSING  # the kind (choose it with vehicle=NAME)
    # The vehicle's default fixed step [s] (``solver=rk4`` reads it as sim.step_s): small
    # enough that the rk4 error stays below ENTRY_TOLERANCE_M (docs/safety.md).
    rk4_step_s: float = 0.1

    def __post_init__(self) -> None:
        kind_of(self.name, "vehicle.name", self.KIND, VEHICLES, "vehicle")
        positive(self.rk4_step_s, "vehicle.rk4_step_s")


@dataclass
class UnicycleConfig(VehicleConfig):
    """``vehicle=unicycle``: constant speed over ground, the course is the input (eq. 1)."""

    KIND: ClassVar[str] = "unicycle"
    name: str = "unicycle"
    rk4_step_s: float = 0.02


@dataclass
class OtterConfig(VehicleConfig):
    """``vehicle=otter``: the 6-DOF Otter USV (eq. 23) with its course autopilot."""

    KIND: ClassVar[str] = "otter"
    name: str = "otter"
    # Overrides of OtterParameters fields, e.g. {m_payload: 40.0}.
    parameters: dict[str, Any] = field(default_factory=dict)
    autopilot: AutopilotConfig = field(default_factory=AutopilotConfig)
    # How (u₁, u₆) reach the hull: generalized (τ applied directly, the paper's) or
    # propellers (allocation + shaft dynamics + thrust limits, ``propellers``).
    actuators: str = "generalized"
    propellers: PropellerConfig = field(default_factory=PropellerConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        finite_leaves(dict(self.parameters), "vehicle.parameters")
        try:
            params = OtterParameters.from_dict({str(k): x for k, x in self.parameters.items()})
        except ValueError as err:
            raise ConfigError(f"vehicle.parameters: {err}") from err
        choice(self.actuators, "vehicle.actuators", ACTUATORS)
        if not self.uses_propellers and self.propellers != PropellerConfig():
            raise ConfigError(
                "vehicle.propellers.* act only with vehicle.actuators=propellers "
                f"(vehicle.actuators={self.actuators}): set both, or neither"
            )
        propellers = self.propellers.parameters()
        try:  # the resolved lever arms and limits
            Propellers(params, propellers)
        except ValueError as err:
            raise ConfigError(f"vehicle.propellers: {err}") from err
        self._resolved = (params, propellers)

    def otter_parameters(self) -> OtterParameters:
        """The :class:`OtterParameters` of ``parameters`` (checked when the config was built)."""
        return self._resolved[0]

    def propeller_parameters(self) -> PropellerParameters:
        """The :class:`PropellerParameters` of ``propellers`` (checked when it was built)."""
        return self._resolved[1]

    @property
    def uses_propellers(self) -> bool:
        """``actuators=propellers``."""
        return self.actuators == "propellers"
