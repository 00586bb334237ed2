"""Otter USV: 6-DOF model (paper eq. 23), initial conditions, a course autopilot, and its
propellers with their allocation.

The model reproduces Fossen's PythonVehicleSimulator ``otter.py`` (2024-03) with τ applied as a
generalised force (:mod:`safeguard_nn.vehicles.otter.model`) or through the two propellers
(:mod:`~safeguard_nn.vehicles.otter.propellers`, :mod:`~safeguard_nn.vehicles.otter.allocation`,
:mod:`~safeguard_nn.vehicles.otter.actuators`).
"""

from safeguard_nn.vehicles.otter.actuators import (
    Actuators,
    GeneralizedForces,
    PropellerActuators,
)
from safeguard_nn.vehicles.otter.allocation import ThrustAllocation
from safeguard_nn.vehicles.otter.autopilot import (
    CourseAutopilot,
    max_yaw_moment,
    pole_placement_gains,
)
from safeguard_nn.vehicles.otter.equilibrium import hydrostatic_equilibrium, steady_state
from safeguard_nn.vehicles.otter.matrices import OtterMatrices, otter_matrices
from safeguard_nn.vehicles.otter.model import Otter, OtterODE, OtterState
from safeguard_nn.vehicles.otter.parameters import OtterParameters
from safeguard_nn.vehicles.otter.propellers import PropellerParameters, Propellers

__all__ = [
    "Actuators",
    "CourseAutopilot",
    "GeneralizedForces",
    "Otter",
    "OtterMatrices",
    "OtterODE",
    "OtterParameters",
    "OtterState",
    "PropellerActuators",
    "PropellerParameters",
    "Propellers",
    "ThrustAllocation",
    "hydrostatic_equilibrium",
    "max_yaw_moment",
    "otter_matrices",
    "pole_placement_gains",
    "steady_state",
]
