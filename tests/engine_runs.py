"""A training iteration of the Otter on a few paper scenarios, on either engine (shared by the
engine-equivalence tests)."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import Tensor

from safeguard_nn.assembly.build import build_loss_weights, build_scenarios, build_setup
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.scoring.loss import evaluate_loss
from safeguard_nn.sim.setup import SimulationSetup
from safeguard_nn.vehicles.trajectory import Trajectory
from tests.hydra_config import compose_config


def otter_loss_and_gradient(
    engine: str, overrides: list[str], checkpoint: Path, scenarios: tuple[int, ...]
) -> tuple[SimulationSetup, Trajectory, Tensor, float]:
    """One training iteration's loss and gradient w.r.t. the network of ``checkpoint`` on the
    paper scenarios ``scenarios``, on ``engine`` (``fused`` or ``torchdiffeq``);
    used by tests/test_fused_rk4.py and tests/test_propellers.py."""
    if engine == "torchdiffeq":
        overrides = [*overrides, "sim.compile=false"]
    cfg = compose_config("train", overrides)
    sc = build_scenarios(cfg).subset(scenarios)
    setup = build_setup(cfg, scenarios=sc, saturation=load_saturation(checkpoint))
    assert (setup.fused is not None) == (engine == "fused")
    traj, lb = evaluate_loss(setup, build_loss_weights(cfg))
    lb.total.backward()
    grad = torch.cat([p.grad.reshape(-1) for p in setup.saturation.parameters()])  # type: ignore[union-attr]
    return setup, traj, grad, float(lb.total.detach())
