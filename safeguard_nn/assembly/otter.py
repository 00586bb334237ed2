"""Build the Otter's parts from a typed run config: the plant, the course autopilot, the
actuators (``vehicle/actuators``), the force ↔ speed maps of the scenario sets, the closed loop and
its initial state. Used by :mod:`safeguard_nn.assembly.build`."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass

import torch
from torch import Tensor

from safeguard_nn.config.schema import RunConfig
from safeguard_nn.config.vehicle_kinds import (
    GeneralizedActuatorsConfig,
    OtterConfig,
    PropellerActuatorsConfig,
)
from safeguard_nn.errors import ConfigError
from safeguard_nn.guidance.law import GuidanceParameters
from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.scenarios.currents import start_in_current
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.vehicles.otter.actuators import Actuators, GeneralizedForces, PropellerActuators
from safeguard_nn.vehicles.otter.allocation import ThrustAllocation
from safeguard_nn.vehicles.otter.autopilot import CourseAutopilot
from safeguard_nn.vehicles.otter.equilibrium import (
    steady_speed,
    steady_state,
    surge_force_for_speed,
)
from safeguard_nn.vehicles.otter.model import Otter
from safeguard_nn.vehicles.otter.propellers import Propellers
from safeguard_nn.vehicles.otter_closed_loop import OtterClosedLoop

__all__ = [
    "OtterParts",
    "build_actuators",
    "build_autopilot",
    "otter_config",
    "otter_initial_state",
    "otter_model",
    "otter_parts",
    "otter_setup",
    "speed_maps",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class OtterParts:
    """The configured Otter's plant, course autopilot and actuators, built once per setup
    (:func:`otter_parts`) and handed to everything that needs them: the scenario sets' force ↔
    speed maps, the saturation's speed floor and the closed loop."""

    otter: Otter
    autopilot: CourseAutopilot
    actuators: Actuators


def otter_parts(cfg: RunConfig, dtype: torch.dtype = torch.float64) -> OtterParts:
    """The plant of ``vehicle.parameters`` in ``dtype``, its autopilot and its actuators (the
    propellers, when configured, built once for both)."""
    v = otter_config(cfg)
    otter = otter_model(v, dtype)
    propellers = (
        _propellers(v, otter) if isinstance(v.actuators, PropellerActuatorsConfig) else None
    )
    return OtterParts(
        otter, build_autopilot(v, otter, propellers), build_actuators(v, otter, propellers)
    )


def otter_config(cfg: RunConfig | OtterConfig) -> OtterConfig:
    """The Otter of ``vehicle=otter`` (or ``cfg`` itself); with another vehicle the default
    Otter, whose steady state relates the scenario sets' forces and speeds for every vehicle."""
    if isinstance(cfg, OtterConfig):
        return cfg
    return (
        cfg.vehicle
        if isinstance(cfg.vehicle, OtterConfig)
        else OtterConfig(actuators=GeneralizedActuatorsConfig())
    )


def otter_model(cfg: RunConfig | OtterConfig, dtype: torch.dtype) -> Otter:
    """The plant of ``vehicle.parameters``."""
    return Otter(otter_config(cfg).otter_parameters(), dtype=dtype)


def build_autopilot(
    cfg: RunConfig | OtterConfig, otter: Otter, propellers: Propellers | None = None
) -> CourseAutopilot:
    """The Otter's course autopilot of ``vehicle.autopilot`` (null gains: pole placement).

    A null ``u6_max`` is the bollard-pull limit
    :func:`~safeguard_nn.vehicles.otter.autopilot.max_yaw_moment`; with propellers it is the
    largest yaw moment of the configured propellers (``propellers``, else built from
    ``vehicle.actuators``; the same 73.6 N m unless it changes the limits or the lever arms).
    """
    vehicle = otter_config(cfg)
    ap_cfg = {k: v for k, v in asdict(vehicle.autopilot).items() if v is not None}
    if "u6_max" not in ap_cfg and isinstance(vehicle.actuators, PropellerActuatorsConfig):
        ap_cfg["u6_max"] = (propellers or _propellers(vehicle, otter)).max_yaw_moment
    return CourseAutopilot(otter, **{k: float(v) for k, v in ap_cfg.items()})


def _propellers(v: OtterConfig, otter: Otter) -> Propellers:
    """The propellers of ``vehicle/actuators=propellers``."""
    assert isinstance(v.actuators, PropellerActuatorsConfig)
    try:
        return Propellers(otter.params, v.actuators.propeller_parameters())
    except ValueError as err:
        raise ConfigError(f"vehicle.actuators: {err}") from err


def build_actuators(
    cfg: RunConfig | OtterConfig, otter: Otter, propellers: Propellers | None = None
) -> Actuators:
    """The actuators of the ``vehicle.actuators`` kind (propellers: ``propellers``, else built
    from its fields)."""
    v = otter_config(cfg)
    kind = v.actuators
    if isinstance(kind, GeneralizedActuatorsConfig):
        return GeneralizedForces()
    if not isinstance(kind, PropellerActuatorsConfig):
        raise TypeError(f"no actuators of the config kind {type(kind).__name__}")
    propellers = propellers or _propellers(v, otter)
    try:
        allocation = ThrustAllocation(
            propellers, str(kind.allocation), float(kind.thrust_blend_newtons)
        )
    except ValueError as err:
        raise ConfigError(f"vehicle.actuators: {err}") from err
    return PropellerActuators(propellers, allocation)


def speed_maps(parts: OtterParts) -> tuple[Callable[[Tensor], Tensor], Callable[[Tensor], Tensor]]:
    """``(steady_speed, force_for_speed)`` of the Otter and actuators of ``parts``: surge force
    [N] → steady surge speed [m/s] and back.

    With propellers the steady speed is that of the force the propellers deliver (a demand above
    their largest surge force runs at the saturated thrust), and a speed the propellers cannot
    reach maps to that largest force: the scenario runs slower than asked (the set records the
    speed reached), and :func:`otter_setup` warns.
    """
    otter, actuators = parts.otter, parts.actuators
    if isinstance(actuators, GeneralizedForces):
        return (lambda f: steady_speed(otter, f)), (lambda v: surge_force_for_speed(otter, v))
    limit = actuators.max_surge_force

    def speed(force: Tensor) -> Tensor:
        return steady_speed(otter, actuators.delivered_surge_force(force.to(otter.dtype)))

    def force(v: Tensor) -> Tensor:
        return torch.clamp(surge_force_for_speed(otter, v), max=limit)

    return speed, force


def otter_initial_state(loop: OtterClosedLoop, sc: ScenarioSet) -> Tensor:
    """x₀ of the Otter closed loop: the steady state of the surge force each scenario's
    actuators deliver (relative to the water when there is a current), at the start, heading
    as given, the actuators in their steady state."""
    delivered = loop.actuators.delivered_surge_force(sc.surge_force.to(loop.otter.dtype))
    x_otter = steady_state(loop.otter, delivered, heading=sc.heading, position_ne=sc.start)
    if bool((sc.current != 0).any()):
        x_otter = start_in_current(x_otter, sc.current, sc.heading)
    return loop.initial_state(x_otter, sc.theta0)


def otter_setup(
    parts: OtterParts,
    sc: ScenarioSet,
    sat: Saturation,
    guidance: GuidanceParameters,
    obstacle_velocity: Tensor | None = None,
    obstacle_side: Tensor | None = None,
    behaviour_forces: Tensor | None = None,
) -> tuple[OtterClosedLoop, Tensor]:
    """The Otter closed loop of ``parts`` on ``sc`` and its initial state (moving obstacles: the
    velocities and COLREG sides of :func:`safeguard_nn.assembly.moving.obstacle_motion`;
    SB-MPC: the surge forces of its speed factors, :func:`safeguard_nn.assembly.sbmpc.
    behaviour_table`).

    With propellers, scenarios that ask for the propellers' largest surge force or more (a
    surge force above it, or a speed above the top speed, which :func:`speed_maps` maps to it)
    run at the saturated thrust: logged as a warning (count, the force and the speed reached).
    """
    otter, autopilot, actuators = parts.otter, parts.autopilot, parts.actuators
    if isinstance(actuators, PropellerActuators) and actuators.allocation.mode == "pvs":
        log.warning(
            "vehicle.actuators.allocation=pvs: Fossen's allocation (forward map for both signs, "
            "exact square root with an infinite slope at zero thrust): for comparisons with "
            "the reference, not for training (docs/propellers.md)"
        )
    limit = actuators.max_surge_force
    saturated = sc.surge_force >= limit * (1.0 - 1e-12)
    if bool(saturated.any()):
        speed = float(steady_speed(otter, torch.tensor(limit, dtype=otter.dtype)))
        log.warning(
            "%d of %d scenarios ask for the propellers' full thrust or more (surge force up "
            "to %.1f N, or a speed above the top speed): they run at the saturated thrust "
            "%.1f N, %.2f m/s steady (docs/propellers.md)",
            int(saturated.sum()),
            len(sc),
            float(sc.surge_force.max()),
            limit,
            speed,
        )
    current = sc.current if bool((sc.current != 0).any()) else None
    loop = OtterClosedLoop(
        otter,
        autopilot,
        sc.path,
        sc.surge_force,
        sat,
        sc.obstacles,
        guidance,
        current,
        actuators,
        obstacle_velocity,
        obstacle_side,
        behaviour_forces,
    )
    return loop, otter_initial_state(loop, sc)
