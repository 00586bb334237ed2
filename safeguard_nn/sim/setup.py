"""A ready-to-simulate closed loop (what :func:`safeguard_nn.sim.solve.run_setup` runs), and the
public door to the private fused engine: :func:`fused_engine` and :func:`on_step_grid`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from torch import Tensor, nn

from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.sim._fused.rk4 import FusedRK4, step_indices

__all__ = ["SimulationSetup", "fused_engine", "on_step_grid"]


def fused_engine(system: nn.Module, step_s: float) -> FusedRK4:
    """The fused rk4 engine (AOT-compiled stages, discrete adjoint) for ``system`` at step h."""
    return FusedRK4(system, step_s)


def on_step_grid(t: Tensor, step_s: float) -> bool:
    """Whether the output times ``t`` lie on the grid t₀ + k h the fused engine needs."""
    try:
        step_indices(t, step_s)
    except ValueError:
        return False
    return True


@dataclass
class SimulationSetup:
    """A ready-to-simulate closed loop: the ODE function, x₀, the output times, solver args."""

    system: nn.Module
    x0: Tensor
    t: Tensor
    scenarios: ScenarioSet
    saturation: Saturation
    method: str
    options: dict[str, Any] | None
    rtol: float
    atol: float
    adjoint: bool
    rhs: Callable[[Tensor, Tensor], Tensor] | None = None
    fused: FusedRK4 | None = None

    def __post_init__(self) -> None:
        if self.rhs is None:
            self.rhs = self.system
