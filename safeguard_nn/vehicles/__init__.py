"""The vehicles and their closed loops: the Otter USV (eq. 23, :mod:`safeguard_nn.vehicles.otter`),
the unicycle (eq. 1), and the :class:`Trajectory` every closed loop returns.

Each closed loop is a torchdiffeq ODE function ``forward(t, x)`` with named states and a
``trajectory(t, xs)`` that assembles the result object; the plant has no integrator and no
controller state beyond the loop's own states.
"""

from safeguard_nn.vehicles.closed_loop import ClosedLoop
from safeguard_nn.vehicles.otter_closed_loop import OtterClosedLoop, OtterLoopState
from safeguard_nn.vehicles.trajectory import Trajectory
from safeguard_nn.vehicles.unicycle import UnicycleClosedLoop, UnicycleState

__all__ = [
    "ClosedLoop",
    "OtterClosedLoop",
    "OtterLoopState",
    "Trajectory",
    "UnicycleClosedLoop",
    "UnicycleState",
]
