"""Otter USV: 6-DOF model (paper eq. 23), initial conditions and a course autopilot.

The model reproduces Fossen's PythonVehicleSimulator ``otter.py`` (2024-03) with τ applied as a
generalised force; see :mod:`safeguard_nn.vehicles.otter.model` for the equations and conventions.
"""

from safeguard_nn.vehicles.otter.autopilot import (
    CourseAutopilot,
    max_yaw_moment,
    pole_placement_gains,
)
from safeguard_nn.vehicles.otter.equilibrium import hydrostatic_equilibrium, steady_state
from safeguard_nn.vehicles.otter.matrices import OtterMatrices, otter_matrices
from safeguard_nn.vehicles.otter.model import Otter, OtterODE, OtterState
from safeguard_nn.vehicles.otter.parameters import OtterParameters

__all__ = [
    "CourseAutopilot",
    "Otter",
    "OtterMatrices",
    "OtterODE",
    "OtterParameters",
    "OtterState",
    "hydrostatic_equilibrium",
    "max_yaw_moment",
    "otter_matrices",
    "pole_placement_gains",
    "steady_state",
]
