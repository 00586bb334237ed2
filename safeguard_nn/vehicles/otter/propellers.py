"""The Otter's two fixed propellers: shaft-speed dynamics and thrust (the plant side).

Fossen's PythonVehicleSimulator ``otter.py`` (the project's reference,
``../shared/reference/otter_pvs_actuators.json``) models the Otter's actuators as two shaft speeds
n = (n₁, n₂) [rad/s] (left/port, right/starboard) with a first-order lag and a quadratic thrust:

    n̄ᵢ = sat(nᵢ, n_min, n_max)                     (the physical shaft-speed limits)
    Tᵢ = k_pos n̄ᵢ |n̄ᵢ|  if n̄ᵢ > 0,  k_neg n̄ᵢ |n̄ᵢ|  otherwise      [N]
    τ = (T₁ + T₂, 0, 0, 0, 0, −l₁ T₁ − l₂ T₂)                       [N, N m]
    ṅ = (n_c − n̄) / T_n                                              [rad/s²]

with the shaft-speed command n_c (from :mod:`safeguard_nn.vehicles.otter.allocation`) and the
propellers at y = l₁ (port, < 0) and y = l₂ (starboard, > 0). As in the reference, the *actual*
shaft speed is clipped inside the model before both the thrust and the lag (in continuous time a
command beyond the limits would wind n up beyond them, so the drives of
:class:`~safeguard_nn.vehicles.otter.actuators.PropellerActuators` limit the command). The limits
are derived from the bollard pulls, as PVS does: n_max = √(½ F_fwd g / k_pos),
n_min = −√(½ F_rev g / k_neg), so each propeller gives at most half the bollard pull and the largest
yaw moment, one propeller at n_max and the other at n_min, is exactly the course autopilot's
u₆_max (:func:`~safeguard_nn.vehicles.otter.autopilot.max_yaw_moment`, 73.6 N m).

The shaft speeds are plant states; the allocation (a controller) is not part of this module.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from safeguard_nn.vehicles.otter.parameters import OtterParameters

__all__ = ["PropellerParameters", "Propellers"]


@dataclass(frozen=True)
class PropellerParameters:
    """Propeller data of the Otter (SI units; defaults = PVS ``otter.py``).

    Attributes:
        T_n: Time constant of the shaft-speed lag [s].
        k_pos: Thrust coefficient for forward thrust (n > 0) [N s²/rad²].
        k_neg: Thrust coefficient for reverse thrust (n ≤ 0) [N s²/rad²].
        n_max: Largest shaft speed [rad/s]; None = √(½ bollard_pull_fwd g / k_pos).
        n_min: Smallest (most negative) shaft speed [rad/s];
            None = −√(½ bollard_pull_rev g / k_neg).
        l1: Lateral position of the left (port) propeller, body y [m]; None = −pontoon_y.
        l2: Lateral position of the right (starboard) propeller [m]; None = +pontoon_y.
    """

    T_n: float = 0.1
    k_pos: float = 0.02216 / 2.0
    k_neg: float = 0.01289 / 2.0
    n_max: float | None = None
    n_min: float | None = None
    l1: float | None = None
    l2: float | None = None

    def __post_init__(self) -> None:
        for name in ("T_n", "k_pos", "k_neg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"propeller {name} must be > 0, got {value}")
        if self.n_max is not None and not self.n_max > 0:
            raise ValueError(f"propeller n_max must be > 0, got {self.n_max}")
        if self.n_min is not None and not self.n_min < 0:
            raise ValueError(f"propeller n_min must be < 0, got {self.n_min}")
        if self.l1 is not None and self.l2 is not None and not self.l1 < 0 < self.l2:
            raise ValueError(
                f"propellers need l1 < 0 < l2 (port, starboard), got {self.l1}, {self.l2}"
            )

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> PropellerParameters:
        """Parameters from a mapping of field names (unknown names raise ``ValueError``)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown propeller parameters {unknown}; known: {sorted(known)}")
        converted: dict[str, Any] = {k: None if v is None else float(v) for k, v in values.items()}
        return cls(**converted)


class Propellers(nn.Module):
    """Shaft-speed lag and thrust of the Otter's two propellers (see the module docstring).

    Args:
        vessel: The Otter's physical parameters (bollard pulls, g, pontoon_y for the defaults).
        params: Propeller data.

    Attributes (resolved, floats): ``T_n`` [s], ``k_pos``, ``k_neg`` [N s²/rad²], ``n_max``,
    ``n_min`` [rad/s], ``l1``, ``l2`` [m], ``max_thrust`` (> 0) and ``min_thrust`` (< 0) of one
    propeller [N].
    """

    def __init__(
        self, vessel: OtterParameters | None = None, params: PropellerParameters | None = None
    ) -> None:
        super().__init__()
        v = vessel if vessel is not None else OtterParameters()
        p = params if params is not None else PropellerParameters()
        self.params = p
        self.T_n = float(p.T_n)
        self.k_pos = float(p.k_pos)
        self.k_neg = float(p.k_neg)
        self.n_max = float(
            p.n_max if p.n_max is not None else _limit(v.bollard_pull_fwd, v.g, p.k_pos)
        )
        self.n_min = float(
            p.n_min if p.n_min is not None else -_limit(v.bollard_pull_rev, v.g, p.k_neg)
        )
        self.l1 = float(p.l1 if p.l1 is not None else -v.pontoon_y)
        self.l2 = float(p.l2 if p.l2 is not None else v.pontoon_y)
        if not self.l1 < 0 < self.l2:
            raise ValueError(f"propellers need l1 < 0 < l2, got {self.l1}, {self.l2}")
        self.max_thrust = self.k_pos * self.n_max**2
        self.min_thrust = -self.k_neg * self.n_min**2

    # ------------------------------------------------------------------ plant
    def clip(self, n: Tensor) -> Tensor:
        """The shaft speeds clipped to [n_min, n_max] (..., 2) [rad/s]."""
        return torch.clamp(n, self.n_min, self.n_max)

    def thrust(self, n: Tensor) -> Tensor:
        """Thrust (T₁, T₂) (..., 2) [N] of actual shaft speeds n (..., 2) [rad/s] (clipped)."""
        nc = self.clip(n)
        return torch.where(nc > 0, self.k_pos * nc, self.k_neg * nc) * nc.abs()

    def force_of_thrust(self, thrust: Tensor) -> Tensor:
        """τ = (T₁ + T₂, 0, 0, 0, 0, −l₁T₁ − l₂T₂) (..., 6) [N, N m] of thrusts (..., 2)."""
        t1, t2 = thrust[..., 0], thrust[..., 1]
        zero = torch.zeros_like(t1)
        yaw = -self.l1 * t1 - self.l2 * t2
        return torch.stack((t1 + t2, zero, zero, zero, zero, yaw), dim=-1)

    def force(self, n: Tensor) -> Tensor:
        """Generalised force τ (..., 6) [N, N m] of the actual shaft speeds n (..., 2) [rad/s]."""
        return self.force_of_thrust(self.thrust(n))

    def shaft_rate(self, n: Tensor, n_command: Tensor) -> Tensor:
        """ṅ = (n_c − sat(n)) / T_n (..., 2) [rad/s²]."""
        return (n_command - self.clip(n)) / self.T_n

    def forward(self, n: Tensor, n_command: Tensor) -> tuple[Tensor, Tensor]:
        """``(τ, ṅ)`` of actual shaft speeds n and commands n_c, both (..., 2) [rad/s]."""
        return self.force(n), self.shaft_rate(n, n_command)

    # ------------------------------------------------------------------ limits
    @property
    def max_surge_force(self) -> float:
        """Largest surge force, both propellers at n_max [N] (239.4 N for the defaults)."""
        return 2.0 * self.max_thrust

    @property
    def yaw_moment_limits(self) -> tuple[float, float]:
        """(N_min, N_max) [N m]: starboard at n_max and port at n_min, and the reverse."""
        stbd_fwd = -self.l1 * self.min_thrust - self.l2 * self.max_thrust
        port_fwd = -self.l1 * self.max_thrust - self.l2 * self.min_thrust
        return stbd_fwd, port_fwd

    @property
    def max_yaw_moment(self) -> float:
        """Largest |yaw moment| [N m]: port at n_max and starboard at n_min (or the reverse)."""
        stbd_fwd, port_fwd = self.yaw_moment_limits
        return min(port_fwd, -stbd_fwd)

    # The thrust box: T₁ = (N + l₂X)/(l₂ − l₁) and T₂ = (−l₁X − N)/(l₂ − l₁) inside
    # [min_thrust, max_thrust], solved for the one demand given the other.
    def yaw_moment_range(self, surge_force: Tensor) -> tuple[Tensor, Tensor]:
        """(N_lo, N_hi) (...) [N m] the thrust box leaves with surge force X (...) [N] held
        (empty, N_lo > N_hi, outside [2 T_min, 2 T_max])."""
        lo, hi, l1, l2 = self.min_thrust, self.max_thrust, self.l1, self.l2
        width = l2 - l1
        n_lo = torch.maximum(width * lo - l2 * surge_force, -l1 * surge_force - width * hi)
        n_hi = torch.minimum(width * hi - l2 * surge_force, -l1 * surge_force - width * lo)
        return n_lo, n_hi

    def surge_force_range(self, yaw_moment: Tensor) -> tuple[Tensor, Tensor]:
        """(X_lo, X_hi) (...) [N] the thrust box leaves with yaw moment N (...) [N m] held."""
        lo, hi, l1, l2 = self.min_thrust, self.max_thrust, self.l1, self.l2
        width = l2 - l1
        x_lo = torch.maximum((width * lo - yaw_moment) / l2, (width * lo + yaw_moment) / -l1)
        x_hi = torch.minimum((width * hi - yaw_moment) / l2, (width * hi + yaw_moment) / -l1)
        return x_lo, x_hi

    def yaw_moment_at_surge(self, surge_force: float) -> float:
        """Largest |yaw moment| [N m] the thrust limits allow with surge force X held [N]
        (0 outside [2 T_min, 2 T_max]; the surge-first priority's limit)."""
        n_lo, n_hi = self.yaw_moment_range(torch.tensor(surge_force, dtype=torch.float64))
        return max(0.0, min(float(n_hi), -float(n_lo)))


def _limit(bollard_pull_kgf: float, g: float, k: float) -> float:
    """√(½ F g / k) [rad/s]: the shaft speed at which one propeller gives half the bollard pull."""
    return math.sqrt(0.5 * bollard_pull_kgf * g / k)
