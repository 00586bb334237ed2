"""Measurements of the propeller model (docs/propellers.md), printed as one JSON object.

* ``blend``: the smooth inverse of the thrust map near zero thrust
  (``vehicle.actuators.thrust_blend_newtons`` ε ∈ {0, 1, 4} N) on the 81 paper training scenarios
  with ``pretrained/otter.ckpt`` and the default settings: total loss, whether the gradient of the
  loss w.r.t. the network is finite, its cosine against ε = 0, and the largest position difference
  against ε = 0;
* ``accuracy``: the default rk4 (0.1 s) and rk4 at 0.05 s against dopri5 at rtol = atol = 1e-9 on
  the same 81 scenarios, the paper's law (``safeguard=paper``) with tanh a = 6 m, as
  ``tests/test_accuracy.py`` does for generalised forces.

Usage::

    python benchmarks/propellers.py --threads 1 > propellers.json
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from typing import Any

import torch

from safeguard_nn.assembly.build import build_loss_weights, build_setup
from safeguard_nn.config.composition import CONF_DIR, compose, to_typed
from safeguard_nn.config.schema import TrainConfig
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import TanhSaturation
from safeguard_nn.scoring.loss import evaluate_loss
from safeguard_nn.sim.solve import run_setup

PROPELLERS = ["vehicle/actuators=propellers", "logger=none"]


def _cfg(overrides: list[str]) -> TrainConfig:
    return to_typed(compose("train", [*PROPELLERS, *overrides], CONF_DIR), TrainConfig)


def blend(values: tuple[float, ...] = (0.0, 1.0, 4.0)) -> dict[str, Any]:
    """Loss, gradient and trajectory for each ε [N] (see the module docstring)."""
    runs: dict[float, dict[str, Any]] = {}
    for eps in values:
        cfg = _cfg([f"vehicle.actuators.thrust_blend_newtons={eps}"])
        sat = load_saturation("pretrained/otter.ckpt")
        setup = build_setup(cfg, saturation=sat)
        traj, lb = evaluate_loss(setup, build_loss_weights(cfg))
        lb.total.backward()
        grad = torch.cat([p.grad.reshape(-1) for p in sat.parameters() if p.grad is not None])
        shafts = traj.x[..., -2:].detach()
        runs[eps] = {
            "p": traj.p.detach(),
            "grad": grad,
            "loss": float(lb.total.detach()),
            "reversing": int((shafts.min(dim=0).values < 0).any(dim=-1).sum()),
        }
    exact = runs[values[0]]
    out: dict[str, Any] = {}
    for eps, r in runs.items():
        out[f"{eps:g}"] = {
            "loss": r["loss"],
            "loss_rel_diff_vs_exact": (r["loss"] - exact["loss"]) / exact["loss"],
            "grad_finite": bool(torch.isfinite(r["grad"]).all()),
            "grad_norm": float(r["grad"].norm()),
            "grad_cosine_vs_exact": float(
                torch.nn.functional.cosine_similarity(r["grad"], exact["grad"], dim=0)
            ),
            "max_position_diff_vs_exact_m": float((r["p"] - exact["p"]).norm(dim=-1).max()),
            "scenarios_with_a_reversing_shaft": r["reversing"],
        }
    return out


def accuracy() -> dict[str, Any]:
    """Position error of rk4 at 0.1 s and 0.05 s against dopri5 at 1e-9 [m]."""
    base = ["safeguard=paper"]
    sat = TanhSaturation(6.0)

    def positions(overrides: list[str]) -> torch.Tensor:
        with torch.no_grad():
            return run_setup(build_setup(_cfg([*base, *overrides]), saturation=sat)).p

    ref = positions(["solver=dopri5", "sim.rtol=1e-9", "sim.atol=1e-9", "sim.compile=false"])
    out: dict[str, Any] = {"reference": "dopri5 rtol = atol = 1e-9", "scenarios": ref.shape[1]}
    for h in (0.1, 0.05):
        err = (positions([f"sim.step_s={h}"]) - ref).norm(dim=-1)
        out[f"rk4_{h:g}_max_position_error_m"] = float(err.max())
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module docstring."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--threads", type=int, default=None, help="torch.set_num_threads")
    ap.add_argument("--no-accuracy", action="store_true", help="skip the dopri5 comparison")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    if args.threads:
        torch.set_num_threads(args.threads)
    res: dict[str, Any] = {"blend": blend()}
    if not args.no_accuracy:
        res["accuracy"] = accuracy()
    sys.stdout.write(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
