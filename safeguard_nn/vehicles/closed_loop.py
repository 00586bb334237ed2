"""The one protocol every closed loop of the package follows (the Otter's and the unicycle's).

A closed loop is a torchdiffeq ODE function ``forward(t, x)`` over batched states (S, n_x)
with named slices (``OtterLoopState``, ``UnicycleState``), and ``trajectory(t, xs)`` assembles
the :class:`~safeguard_nn.vehicles.trajectory.Trajectory` result object from its solution.
:func:`safeguard_nn.sim.solve.simulate` takes any object of this shape.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from torch import Tensor

from safeguard_nn.vehicles.trajectory import Trajectory

__all__ = ["ClosedLoop"]


@runtime_checkable
class ClosedLoop(Protocol):
    """What :func:`~safeguard_nn.sim.solve.simulate` needs: an ODE function and a way to build
    the result object."""

    def __call__(self, t: Tensor, x: Tensor) -> Tensor: ...

    def trajectory(self, t: Tensor, xs: Tensor) -> Trajectory: ...
