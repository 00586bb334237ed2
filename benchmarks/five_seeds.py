"""The five-seed table of issue 30: do default training runs learn, stay safe and pay?

For the run directories of ``python train.py seed=k torch_threads=1 logger.progress=false
hydra.run.dir=DIR_k`` (k = 0 … 4) this prints one JSON object with, per run:

- ``iterates_with_entry``: training iterates whose simulation entered an obstacle
  (``safety/entered`` > 0 in the run's TensorBoard events) out of the iterations run;
- ``fig5`` / ``fig6``: ``last.ckpt`` on the Fig. 5 (3.5 m/s) and Fig. 6 (2.2 m/s) sets, the
  objective (``loss.kind=encounter``) and its ratio to the best safe tanh read from the
  comparison JSONs (``--comparison-3-5``, ``--comparison-2-2``: the files that
  ``python -m safeguard_nn.studies.paper_comparison`` writes), max |cross-track|, return time
  after the closest approach, min clearance and entries;
- ``random``: entries and min clearance on the safety report's 1,000 random Otter encounters
  (currents ≤ 0.5 m/s; ``--random 0`` skips them);

and ``max_abs_delta_a_phi_m``: max |a_φ,i − a_φ,j| over every pair of runs on a fixed input
grid (B ∈ [−12, 0] m, z_o at every 15°, ν₁ ∈ {1.5, 2.5, 3.5} m/s, ν₂ = 0): 0 would mean two
runs ended with the same function (issue 17's seeds 1–4 did). Command (docs/otter_safety.md)::

    python benchmarks/five_seeds.py RUN_0 RUN_1 RUN_2 RUN_3 RUN_4 \\
        --comparison-3-5 docs/figures/otter_safeguard/comparison_3_5.json \\
        --comparison-2-2 docs/figures/otter_safeguard/comparison_2_2.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from safeguard_nn.assembly.build import build_scenarios
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import NeuralSaturation
from safeguard_nn.studies.paper_comparison import comparison_config, simulate_variant
from safeguard_nn.studies.safety import simulate_clearance
from safeguard_nn.studies.safety_report import ReportSettings, report_config


def input_grid() -> tuple[torch.Tensor, torch.Tensor]:
    """B (M,) and y (M, 4) of the fixed grid of the module docstring, float64."""
    b = torch.linspace(-12.0, 0.0, 25, dtype=torch.float64)
    ang = torch.deg2rad(torch.arange(0.0, 360.0, 15.0, dtype=torch.float64))
    u = torch.tensor([1.5, 2.5, 3.5], dtype=torch.float64)
    bb, aa, uu = torch.meshgrid(b, ang, u, indexing="ij")
    y = torch.stack((aa.cos(), aa.sin(), uu, torch.zeros_like(uu)), -1).reshape(-1, 4)
    return bb.reshape(-1), y


def iterates_with_entry(run: Path) -> tuple[int, int]:
    """(iterates whose simulation entered, iterations) from the run's TensorBoard events."""
    acc = EventAccumulator(str(run / "tensorboard"), size_guidance={"scalars": 0})
    acc.Reload()
    events = acc.Scalars("safety/entered")
    return sum(e.value > 0 for e in events), len(events)


def best_safe_tanh(path: Path) -> dict[str, Any]:
    """The safe tanh row with the lowest objective of a comparison JSON."""
    rows = json.loads(path.read_text())["rows"]
    safe = [r for r in rows if r["a"] is not None and r["entered"] == 0]
    return min(safe, key=lambda r: r["objective_total"])


def figure_set(speed: float, sat: NeuralSaturation, best: dict[str, Any]) -> dict[str, Any]:
    cfg = comparison_config(speed)
    row = simulate_variant(cfg, build_scenarios(cfg), sat, "learned").row
    return {
        "objective": row["objective_total"],
        "ratio_to_best_safe_tanh": row["objective_total"] / best["objective_total"],
        "paper_loss": row["loss_total"],
        "max_abs_cross_track_m": row["max_abs_cross_track_m"],
        "return_after_cpa_s": row["return_after_cpa_s"],
        "min_clearance_m": row["min_clearance_m"],
        "entered": row["entered"],
    }


def random_set(sat: NeuralSaturation, count: int) -> dict[str, Any]:
    cfg = report_config("otter", count, ReportSettings(compile=False), 0.1, 90.0)
    r = simulate_clearance(cfg, build_scenarios(cfg), sat, chunk=250)
    return {"entered": r.entries, "min_clearance_m": float(np.min(r.min_clearance_m))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="training run directories")
    parser.add_argument("--comparison-3-5", type=Path, required=True)
    parser.add_argument("--comparison-2-2", type=Path, required=True)
    parser.add_argument("--random", type=int, default=1000, help="random encounters (0: skip)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    best = {3.5: best_safe_tanh(args.comparison_3_5), 2.2: best_safe_tanh(args.comparison_2_2)}
    B, y = input_grid()
    nets, rows = [], []
    for run in args.runs:
        sat = load_saturation(run / "last.ckpt")
        with torch.no_grad():
            nets.append(sat.a_phi(B, y))
        entered, iterations = iterates_with_entry(run)
        row: dict[str, Any] = {
            "run": str(run),
            "iterates_with_entry": entered,
            "iterations": iterations,
            "fig5": figure_set(3.5, sat, best[3.5]),
            "fig6": figure_set(2.2, sat, best[2.2]),
        }
        if args.random:
            row["random"] = random_set(sat, args.random)
        rows.append(row)
    deltas = [float((a - b).abs().max()) for a, b in itertools.combinations(nets, 2)]
    payload = {
        "best_safe_tanh": {
            str(k): {"a": v["a"], "objective": v["objective_total"]} for k, v in best.items()
        },
        "runs": rows,
        "min_pairwise_max_abs_delta_a_phi_m": min(deltas) if deltas else math.nan,
        "max_abs_delta_a_phi_m": max(deltas) if deltas else math.nan,
    }
    sys.stdout.write(json.dumps(payload, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
