"""Control allocation of the Otter: commanded (surge force, yaw moment) → shaft-speed commands.

The course autopilot commands a yaw moment N and the scenario a surge force X; the two propellers
must deliver both, T₁ + T₂ = X and −l₁T₁ − l₂T₂ = N, i.e.

    T₁ = (N + l₂ X) / (l₂ − l₁),    T₂ = (−l₁ X − N) / (l₂ − l₁),

and each thrust lies in [T_min, T_max]
(:class:`~safeguard_nn.vehicles.otter.propellers.Propellers`).
When the demand is outside that box, the priority decides (``mode``):

* ``yaw_first`` (default): N is clamped to the yaw range of the box and X to the surge range left
  for that N. A hard turn at full speed keeps the full yaw moment and loses surge force. Why yaw
  first: the safeguard's guarantee rests on the course error staying below ē on every obstacle
  boundary (docs/otter_safety.md), i.e. on the yaw authority the course autopilot was designed
  with (u₆_max = 73.6 N m, which the propellers give exactly at X = T_max + T_min = 53 N); the
  surge force is not a control of the guidance law, and losing it slows the vessel, which only
  shortens its turning circle and leaves more time to turn. Measured in docs/propellers.md.
* ``surge_first``: X is clamped to [2 T_min, 2 T_max] and N to the range left for that X (at
  239 N no yaw moment is left at all).
* ``pvs``: Fossen's ``controlAllocation`` exactly: n_c = sgn(u) √|u|, u = B⁻¹ (X, N) with
  B = k_pos [[1, 1], [−l₁, −l₂]], i.e. the forward thrust map inverted for both signs and no
  limits (the plant clips n). For the reference test and comparisons; its √ has an infinite
  derivative at zero thrust.

``yaw_first`` and ``surge_first`` invert each propeller's own map, n = sgn(T) √(|T| / k(T)) with
k_pos for T > 0 and k_neg otherwise, so the allocated thrust is delivered in steady state. Within
|T| < ε = ``thrust_blend_newtons`` the square root is replaced by the cubic c T (5/4 − T²/(4ε²)),
c = 1/√(k ε), which matches it in value and slope at |T| = ε: the map is exact for |T| ≥ ε and its
derivative stays finite (≤ 5c/4) where a propeller reverses, so gradients through a turn are
finite. ε = 0 gives the exact square root.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from safeguard_nn.vehicles.otter.propellers import Propellers

__all__ = ["ALLOCATIONS", "ThrustAllocation"]

#: The allocation priorities (``vehicle.actuators.allocation``).
ALLOCATIONS = ("yaw_first", "surge_first", "pvs")


class ThrustAllocation(nn.Module):
    """``shaft_commands(X, N) -> n_c`` for the Otter's propellers (see the module docstring).

    Args:
        propellers: The plant's propellers (limits, coefficients, lever arms).
        mode: ``yaw_first``, ``surge_first`` or ``pvs``.
        thrust_blend_newtons: ε [N] of the smooth inverse near zero thrust (≥ 0; not used by
            ``pvs``).
    """

    def __init__(
        self, propellers: Propellers, mode: str = "yaw_first", thrust_blend_newtons: float = 1.0
    ) -> None:
        super().__init__()
        if mode not in ALLOCATIONS:
            raise ValueError(f"allocation must be one of {ALLOCATIONS}, got {mode!r}")
        if not (math.isfinite(thrust_blend_newtons) and thrust_blend_newtons >= 0):
            raise ValueError(
                f"thrust_blend_newtons must be finite and >= 0, got {thrust_blend_newtons}"
            )
        self.propellers = propellers
        self.mode = mode
        self.thrust_blend_newtons = float(thrust_blend_newtons)

    def thrusts(self, surge_force: Tensor, yaw_moment: Tensor) -> Tensor:
        """The allocated thrusts (T₁, T₂) (..., 2) [N] for demands X (...) [N], N (...) [N m]
        (unlimited for ``pvs``)."""
        p = self.propellers
        l1, l2 = p.l1, p.l2
        width = l2 - l1
        x, n = torch.broadcast_tensors(surge_force, yaw_moment)
        if self.mode == "yaw_first":
            n = torch.clamp(n, *p.yaw_moment_limits)
            x_lo, x_hi = p.surge_force_range(n)
            x = torch.minimum(torch.maximum(x, x_lo), x_hi)
        elif self.mode == "surge_first":
            x = torch.clamp(x, 2.0 * p.min_thrust, 2.0 * p.max_thrust)
            n_lo, n_hi = p.yaw_moment_range(x)
            n = torch.minimum(torch.maximum(n, n_lo), n_hi)
        t1 = (n + l2 * x) / width
        t2 = (-l1 * x - n) / width
        return torch.stack((t1, t2), dim=-1)

    def shaft_speed_for_thrust(self, thrust: Tensor) -> Tensor:
        """n = sgn(T) √(|T| / k(T)) (..., 2) [rad/s], blended below ε (module docstring)."""
        p = self.propellers
        forward = thrust > 0
        mag = thrust.abs()
        eps = self.thrust_blend_newtons
        safe = torch.where(mag > eps, mag, 1.0)
        root = torch.where(forward, torch.sqrt(safe / p.k_pos), torch.sqrt(safe / p.k_neg))
        exact = torch.sign(thrust) * root
        if eps == 0.0:
            return torch.where(mag > 0, exact, 0.0)
        c_pos, c_neg = 1.0 / math.sqrt(p.k_pos * eps), 1.0 / math.sqrt(p.k_neg * eps)
        linear = torch.where(forward, c_pos * thrust, c_neg * thrust)
        cubic = linear * (1.25 - 0.25 * (thrust / eps) ** 2)
        return torch.where(mag > eps, exact, cubic)

    def shaft_commands(self, surge_force: Tensor, yaw_moment: Tensor) -> Tensor:
        """Shaft-speed commands n_c (..., 2) [rad/s] for demands X (...) [N] and N (...) [N m]."""
        if self.mode == "pvs":
            p = self.propellers
            x, n = torch.broadcast_tensors(surge_force, yaw_moment)
            t = torch.stack(((n + p.l2 * x), (-p.l1 * x - n)), dim=-1) / (p.l2 - p.l1)
            u = t / p.k_pos  # B⁻¹ (X, N) with B = k_pos [[1, 1], [−l₁, −l₂]]
            return torch.sign(u) * torch.sqrt(u.abs())
        return self.shaft_speed_for_thrust(self.thrusts(surge_force, yaw_moment))

    def forward(self, surge_force: Tensor, yaw_moment: Tensor) -> Tensor:
        """Alias of :meth:`shaft_commands`."""
        return self.shaft_commands(surge_force, yaw_moment)

    def delivered_surge_force(self, surge_force: Tensor) -> Tensor:
        """Steady surge force [N] the propellers deliver for a demand X (...) [N] with N = 0:
        X itself for 2ε ≤ |X|, X in [2 T_min, 2 T_max] (``yaw_first``/``surge_first``), the
        nearest limit beyond; ``pvs`` delivers what the clipped plant gives."""
        n_c = self.shaft_commands(surge_force, torch.zeros_like(surge_force))
        return self.propellers.force(n_c)[..., 0]
