"""The one protocol every closed loop of the package follows (the Otter's and the unicycle's).

A closed loop is a torchdiffeq ODE function ``forward(t, x)`` over batched states (S, n_x)
with named slices (``OtterLoopState``, ``UnicycleState``), and ``trajectory(t, xs)`` assembles
the :class:`~safeguard_nn.vehicles.trajectory.Trajectory` result object from its solution.
:func:`safeguard_nn.sim.solve.simulate` takes any object of this shape.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol, runtime_checkable

from torch import Tensor, nn

from safeguard_nn.geometry.paths import Path
from safeguard_nn.vehicles.trajectory import Trajectory

__all__ = ["BehaviourLoop", "ClosedLoop", "apply_to_tables"]


@runtime_checkable
class ClosedLoop(Protocol):
    """What :func:`~safeguard_nn.sim.solve.simulate` needs: an ODE function and a way to build
    the result object."""

    def __call__(self, t: Tensor, x: Tensor) -> Tensor: ...

    def trajectory(self, t: Tensor, xs: Tensor) -> Trajectory: ...


@runtime_checkable
class BehaviourLoop(Protocol):
    """A closed loop that holds an SB-MPC behaviour in its state (``guidance=sbmpc``): what
    :mod:`safeguard_nn.sim.sbmpc` needs besides the ODE function."""

    #: (S, n_P) the held second entry (Otter: surge force [N]; unicycle: speed [m/s]) of each
    #: speed factor of the controller.
    behaviour_table: Tensor | None
    obstacles: Tensor | None
    obstacle_velocity: Tensor | None

    @property
    def held(self) -> slice | None: ...

    def __call__(self, t: Tensor, x: Tensor) -> Tensor: ...

    def trajectory(self, t: Tensor, xs: Tensor) -> Trajectory: ...

    def position_velocity(self, xs: Tensor) -> tuple[Tensor, Tensor]: ...


def apply_to_tables(
    module: nn.Module, fn: Callable[[Tensor], Tensor], names: Sequence[str]
) -> None:
    """Apply ``fn`` (what ``nn.Module.to``, ``.double()``, ... pass to ``_apply``) to a closed
    loop's tables that are plain attributes, not buffers: its ``path`` and the tensors
    ``names`` (obstacles, their velocities and COLREG sides, currents; None is kept). The
    closed loops call it from their ``_apply``, so ``loop.to(device)`` moves the whole loop."""
    path: Path = getattr(module, "path")  # noqa: B009 - every closed loop holds its path
    moved = Path(fn(path.start), fn(path.origin), fn(path.heading), fn(path.curvature))
    setattr(module, "path", moved)  # noqa: B010 - a plain attribute, not a submodule
    for name in names:
        value = getattr(module, name)
        if isinstance(value, Tensor):
            setattr(module, name, fn(value))
