"""``benchmarks/learned_bound.py`` (issue 17, point 5): its smooth surrogate of the nominal set 𝒩
tends to the loss (25)–(28) itself as the temperature goes to 0 — the indicator of eq. (19),
evaluated by :func:`safeguard_nn.scoring.loss.closed_loop_loss` — and its gradient, checked
against central finite differences, reaches the network through the membership weight. On the
unicycle, which is cheap: the surrogate reads only trajectory fields that both closed loops
record (p, σ, κ̄, ε, ω); the Otter's ``constant_guidance=False`` is not exercised here."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import torch

from safeguard_nn.assembly import build_setup
from safeguard_nn.assembly.build import build_loss_weights
from safeguard_nn.config import load_config
from safeguard_nn.scoring.loss import closed_loop_loss
from safeguard_nn.sim.solve import run_setup

ROOT = Path(__file__).resolve().parents[1]


def _script() -> ModuleType:
    path = ROOT / "benchmarks" / "learned_bound.py"
    spec = importlib.util.spec_from_file_location("learned_bound", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["learned_bound"] = module
    spec.loader.exec_module(module)
    return module


def test_surrogate_tends_to_the_loss_and_its_gradient_is_the_slope() -> None:
    bound = _script()
    cfg = load_config(
        "train",
        [
            "vehicle=unicycle",
            "scenario=paper_eval_3_5",
            "sim.engine=torchdiffeq",
            "sim.compile=false",
            "sim.horizon_s=30",
            "sim.samples=301",
            "sim.step_s=0.1",
        ],
    )
    setup = build_setup(cfg)
    weights = build_loss_weights(cfg)
    with torch.no_grad():
        ref = closed_loop_loss(run_setup(setup), weights, setup.scenarios.obstacles)
    # both terms of (25) and both sides of 𝒩 occur, so the test can tell them apart
    assert float(ref.cross_track.sum()) > 0.0 and float(ref.turn_rate.sum()) > 0.0
    assert 0.0 < float(ref.evasive_fraction) < 1.0
    total = float(ref.total)
    cold, cold_total = bound.surrogate_loss(setup, weights, 1e-9)
    assert math.isclose(cold_total, total, rel_tol=1e-12)
    assert math.isclose(float(cold.detach()), total, rel_tol=1e-9)

    params = list(setup.saturation.parameters())
    warm, _ = bound.surrogate_loss(setup, weights, 0.05)
    grads = torch.autograd.grad(warm, params)
    direction = [
        g / torch.linalg.vector_norm(torch.cat([h.flatten() for h in grads])) for g in grads
    ]
    slope = float(sum((g * d).sum() for g, d in zip(grads, direction, strict=True)))
    assert slope > 0.0
    step = 1e-4

    def at(sign: float) -> float:
        with torch.no_grad():
            for p, d in zip(params, direction, strict=True):
                p.add_(sign * step * d)
            value = float(bound.surrogate_loss(setup, weights, 0.05)[0])
            for p, d in zip(params, direction, strict=True):
                p.sub_(sign * step * d)
        return value

    finite = (at(1.0) - at(-1.0)) / (2.0 * step)
    assert math.isclose(finite, slope, rel_tol=1e-3)
