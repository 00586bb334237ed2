"""Simulation: one verb (:func:`simulate`), a ready-to-run :class:`SimulationSetup` and
:func:`run_setup`, the run-time guards (:mod:`safeguard_nn.sim.guards`), and the fused rk4
engine, private in ``safeguard_nn.sim._fused``.
"""

from safeguard_nn.sim.setup import SimulationSetup
from safeguard_nn.sim.solve import run_setup, simulate
from safeguard_nn.vehicles.closed_loop import ClosedLoop

__all__ = ["ClosedLoop", "SimulationSetup", "run_setup", "simulate"]
