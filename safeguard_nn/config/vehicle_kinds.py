"""The ``vehicle`` group as typed data: :class:`OtterConfig` (``vehicle=otter``, eq. 23) and
:class:`UnicycleConfig` (``vehicle=unicycle``, eq. 1), each with only its own fields; the
Otter's actuators are a nested group of kinds, :class:`GeneralizedActuatorsConfig`
(``vehicle/actuators=generalized``, the paper's τ) and :class:`PropellerActuatorsConfig`
(``vehicle/actuators=propellers``, its fields the propellers' and the allocation's).

Registered as ``vehicle/<name>_schema`` and ``vehicle/actuators/<kind>_schema``; each checks
its values when it is built. The Otter's plant parameters and propellers are resolved and
checked here once (:meth:`OtterConfig.otter_parameters`,
:meth:`PropellerActuatorsConfig.propeller_parameters`), and :mod:`safeguard_nn.assembly.otter`
builds the plant, autopilot and actuators from them.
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
    "ActuatorsConfig",
    "AutopilotConfig",
    "GeneralizedActuatorsConfig",
    "OtterConfig",
    "PropellerActuatorsConfig",
    "UnicycleConfig",
    "VehicleConfig",
    "actuator_kinds",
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
class ActuatorsConfig:
    """How (u₁, u₆) reach the Otter's hull (docs/propellers.md): the kind, chosen with
    ``vehicle/actuators=NAME``."""

    KIND: ClassVar[str] = ""

    kind: str = MISSING  # the kind (choose it with vehicle/actuators=NAME)

    def __post_init__(self) -> None:
        kind_of(self.kind, "vehicle.actuators.kind", self.KIND, ACTUATORS, "vehicle/actuators")


@dataclass
class GeneralizedActuatorsConfig(ActuatorsConfig):
    """``vehicle/actuators=generalized``: τ = (u₁, 0, 0, 0, 0, u₆) applied directly (the
    paper's setting), no actuator state."""

    KIND: ClassVar[str] = "generalized"
    kind: str = "generalized"


@dataclass
class PropellerActuatorsConfig(ActuatorsConfig):
    """``vehicle/actuators=propellers``: the two propellers and the allocation
    (docs/propellers.md); defaults = Fossen's ``otter.py``."""

    KIND: ClassVar[str] = "propellers"
    kind: str = "propellers"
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
        super().__post_init__()
        choice(self.allocation, "vehicle.actuators.allocation", ALLOCATIONS)
        non_negative(self.thrust_blend_newtons, "vehicle.actuators.thrust_blend_newtons")
        keys = ("T_n", "k_pos", "k_neg", "n_max", "n_min", "l1", "l2")
        given = {k: getattr(self, k) for k in keys}
        try:
            self._parameters = PropellerParameters.from_dict(
                {k: x for k, x in given.items() if x is not None}
            )
        except ValueError as err:
            raise ConfigError(f"vehicle.actuators: {err}") from err

    def propeller_parameters(self) -> PropellerParameters:
        """The :class:`PropellerParameters` of the given (non-null) fields."""
        return self._parameters


def actuator_kinds() -> tuple[type[ActuatorsConfig], ...]:
    """Every actuator kind's class (``vehicle/actuators/<KIND>_schema``)."""
    return (GeneralizedActuatorsConfig, PropellerActuatorsConfig)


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
    # How (u₁, u₆) reach the hull (vehicle/actuators=generalized | propellers): no default
    # here, so that the option's schema fixes the class (conf/vehicle/otter.yaml: generalized).
    actuators: ActuatorsConfig = MISSING

    def __post_init__(self) -> None:
        super().__post_init__()
        finite_leaves(dict(self.parameters), "vehicle.parameters")
        try:
            self._parameters = OtterParameters.from_dict(
                {str(k): x for k, x in self.parameters.items()}
            )
        except ValueError as err:
            raise ConfigError(f"vehicle.parameters: {err}") from err
        if not isinstance(self.actuators, ActuatorsConfig):
            raise ConfigError(
                "vehicle.actuators must be an actuator kind (GeneralizedActuatorsConfig or "
                f"PropellerActuatorsConfig; vehicle/actuators=NAME), got {self.actuators!r}"
            )
        if isinstance(self.actuators, PropellerActuatorsConfig):
            try:  # the resolved lever arms and limits on this hull
                Propellers(self._parameters, self.actuators.propeller_parameters())
            except ValueError as err:
                raise ConfigError(f"vehicle.actuators: {err}") from err

    def otter_parameters(self) -> OtterParameters:
        """The :class:`OtterParameters` of ``parameters`` (checked when the config was built)."""
        return self._parameters
