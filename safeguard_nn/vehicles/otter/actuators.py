"""How a commanded (surge force X, yaw moment N) reaches the Otter's hull: ``vehicle.actuators``.

* :class:`GeneralizedForces` (``generalized``, the paper's setting): τ = (X, 0, 0, 0, 0, N)
  applied directly, no actuator state.
* :class:`PropellerActuators` (``propellers``): the allocation turns (X, N) into shaft-speed
  commands (:mod:`~safeguard_nn.vehicles.otter.allocation`), limited to the shaft-speed range
  by the drives, the two shaft speeds are plant states with their lag and limits, and τ is the
  thrust of the *actual* shaft speeds (:mod:`~safeguard_nn.vehicles.otter.propellers`).

Both share one signature, ``force(a, X, N) -> (τ, ȧ)`` over the actuator state a (..., n_states),
so the closed loop (:class:`~safeguard_nn.vehicles.otter_closed_loop.OtterClosedLoop`) and the
avoidability oracle (:mod:`safeguard_nn.scoring.avoidability`) wire them the same way.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from safeguard_nn.vehicles.otter.allocation import ThrustAllocation
from safeguard_nn.vehicles.otter.propellers import Propellers

__all__ = ["ACTUATORS", "Actuators", "GeneralizedForces", "PropellerActuators"]

#: The ``vehicle.actuators`` values.
ACTUATORS = ("generalized", "propellers")


class Actuators(nn.Module):
    """Base of the actuator models: ``force(a, X, N) -> (τ (..., 6), ȧ (..., n_states))``."""

    #: Number of actuator states appended to the closed-loop state.
    n_states: int = 0
    #: Largest steady surge force the actuators deliver [N] (inf: no limit).
    max_surge_force: float = float("inf")

    def force(
        self, state: Tensor, surge_force: Tensor, yaw_moment: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Generalised force τ (..., 6) [N, N m] on the hull and the actuator-state rate."""
        raise NotImplementedError

    def initial_state(self, surge_force: Tensor) -> Tensor:
        """Actuator state (..., n_states) in steady state for the demand (X, 0)."""
        raise NotImplementedError

    def delivered_surge_force(self, surge_force: Tensor) -> Tensor:
        """Steady surge force [N] delivered for the demand (X, 0)."""
        raise NotImplementedError


class GeneralizedForces(Actuators):
    """τ = (X, 0, 0, 0, 0, N): the paper's generalised-force input, no actuator state."""

    n_states = 0

    def force(
        self, state: Tensor, surge_force: Tensor, yaw_moment: Tensor
    ) -> tuple[Tensor, Tensor]:
        x, n = torch.broadcast_tensors(surge_force, yaw_moment)
        zero = torch.zeros_like(n)
        tau = torch.stack((x, zero, zero, zero, zero, n), dim=-1)
        return tau, n.new_zeros((*n.shape, 0))

    def initial_state(self, surge_force: Tensor) -> Tensor:
        return surge_force.new_zeros((*surge_force.shape, 0))

    def delivered_surge_force(self, surge_force: Tensor) -> Tensor:
        return surge_force


class PropellerActuators(Actuators):
    """Allocation + two lagged, limited propellers; state a = (n₁, n₂) [rad/s].

    Args:
        propellers: the plant's propellers.
        allocation: the controller's allocation of (X, N) to shaft-speed commands.
    """

    n_states = 2

    def __init__(self, propellers: Propellers, allocation: ThrustAllocation) -> None:
        super().__init__()
        self.propellers = propellers
        self.allocation = allocation
        self.max_surge_force = propellers.max_surge_force

    def force(
        self, state: Tensor, surge_force: Tensor, yaw_moment: Tensor
    ) -> tuple[Tensor, Tensor]:
        command = self.command(surge_force, yaw_moment)
        return self.propellers.force(state), self.propellers.shaft_rate(state, command)

    def command(self, surge_force: Tensor, yaw_moment: Tensor) -> Tensor:
        """Shaft-speed commands (..., 2) [rad/s]: the allocation's, limited to [n_min, n_max]
        by the motor drives (only ``pvs`` commands beyond; without the limit the lag
        ṅ = (n_c − sat(n))/T_n would wind n up past the limits, which PVS's clipped Euler
        update does not)."""
        return self.propellers.clip(self.allocation.shaft_commands(surge_force, yaw_moment))

    def initial_state(self, surge_force: Tensor) -> Tensor:
        return self.command(surge_force, torch.zeros_like(surge_force))

    def delivered_surge_force(self, surge_force: Tensor) -> Tensor:
        return self.allocation.delivered_surge_force(surge_force)
