"""``benchmarks/learned_bound.py`` (issue 17, point 5): its smooth surrogate of the nominal set 𝒩
tends to the loss (25)–(28) itself as the temperature goes to 0 — the indicator of eq. (19),
evaluated by :func:`safeguard_nn.scoring.loss.closed_loop_loss` — and passes a gradient to the
network through σ_φ. On the unicycle, which is cheap: the surrogate reads only trajectory fields
that both closed loops record (p, σ, κ̄, ε, ω)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import torch

from safeguard_nn.config import build_setup, load_config
from safeguard_nn.config.build import build_loss_weights

ROOT = Path(__file__).resolve().parents[1]


def _script() -> ModuleType:
    path = ROOT / "benchmarks" / "learned_bound.py"
    spec = importlib.util.spec_from_file_location("learned_bound", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["learned_bound"] = module
    spec.loader.exec_module(module)
    return module


def test_surrogate_tends_to_the_loss_and_has_a_gradient() -> None:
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
    exact, total = bound.surrogate_loss(setup, weights, None)
    assert math.isclose(float(exact.detach()), total, rel_tol=0.0, abs_tol=0.0)
    assert total > 0.0  # the 30 s horizon contains the evasion of all nine starts
    cold, cold_total = bound.surrogate_loss(setup, weights, 1e-9)
    assert math.isclose(cold_total, total, rel_tol=1e-12)
    assert math.isclose(float(cold.detach()), total, rel_tol=1e-9)
    warm, _ = bound.surrogate_loss(setup, weights, 0.05)
    warm.backward()
    grads = [p.grad for p in setup.saturation.parameters() if p.grad is not None]
    norm = float(torch.linalg.vector_norm(torch.stack([g.norm() for g in grads])))
    assert grads and math.isfinite(norm) and norm > 0.0
