"""SB-MPC's parts from the config (``guidance=sbmpc``): its tuning and the closed loop's table of
what each speed factor holds (docs/sbmpc.md)."""

from __future__ import annotations

import torch
from torch import Tensor

from safeguard_nn.assembly.otter import OtterParts
from safeguard_nn.config.guidance_kinds import SbMpcGuidanceConfig
from safeguard_nn.config.schema import RunConfig
from safeguard_nn.guidance.sbmpc import SbMpcParameters
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.vehicles.otter.equilibrium import steady_speed, surge_force_for_speed

__all__ = ["behaviour_table", "controller"]


def controller(cfg: RunConfig) -> SbMpcParameters | None:
    """SB-MPC's tuning with ``guidance=sbmpc``, else None (the closed-form law)."""
    g = cfg.guidance
    return g.parameters() if isinstance(g, SbMpcGuidanceConfig) else None


def behaviour_table(params: SbMpcParameters, sc: ScenarioSet, parts: OtterParts | None) -> Tensor:
    """(S, n_P) what the closed loop holds for each speed factor P: the unicycle (``parts``
    None) its speed P·v [m/s]; the Otter the constant surge force [N] whose steady speed is P
    times the steady speed of the scenario's own surge force (0 N for P = 0), so P is a factor
    on speed as in the paper, through the same force ↔ speed map as the scenario sets."""
    factors = torch.tensor(params.speed_factors, dtype=sc.start.dtype)
    if parts is None:
        return sc.speed.unsqueeze(-1) * factors
    otter = parts.otter
    speed = steady_speed(otter, sc.surge_force.to(otter.dtype))  # (S,)
    target = speed.unsqueeze(-1) * factors.to(otter.dtype)  # (S, n_P)
    force = surge_force_for_speed(otter, target.clamp(min=1e-6))
    return torch.where(target > 0, force, torch.zeros_like(force)).to(sc.start.dtype)
