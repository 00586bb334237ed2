"""A ready-to-simulate closed loop: what :func:`safeguard_nn.sim.solve.run_setup` runs."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from torch import Tensor, nn

from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.sim._fused.rk4 import FusedRK4

__all__ = ["SimulationSetup"]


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
