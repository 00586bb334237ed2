"""The whole-encounter objective of a network and of tanh(B/a) on the safety report's random set.

Point 4 of issue 30: is the trained network below the best safe tanh on 1,000 random Otter
encounters (currents ≤ 0.5 m/s, the safety report's set), under the same safeguard and the same
objective? Prints one JSON object: per variant the objective summed over the encounters, the
entries and the minimum clearance. Command (docs/otter_safety.md)::

    python benchmarks/random_objective.py --checkpoint pretrained/otter.ckpt \\
        --a 0.001 0.5 1.055 2 3.228 5
"""

from __future__ import annotations

import argparse
import json
import sys

import torch

from safeguard_nn.assembly.build import (
    build_loss_weights,
    build_scenarios,
    build_setup,
    tanh_saturation,
)
from safeguard_nn.geometry.obstacles import entered
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.scoring.loss import evaluate_loss
from safeguard_nn.studies.safety_report import ReportSettings, report_config


def score(sat: Saturation, count: int, chunk: int = 250) -> dict[str, float]:
    """Objective (sum), entries and min clearance of ``sat`` on the report's random set."""
    cfg = report_config("otter", count, ReportSettings(compile=False), 0.1, 90.0)
    sc = build_scenarios(cfg)
    weights = build_loss_weights(cfg)
    total, n_in, worst = 0.0, 0, float("inf")
    for lo in range(0, len(sc), chunk):
        sub = sc.subset(list(range(lo, min(len(sc), lo + chunk))))
        setup = build_setup(cfg, scenarios=sub, saturation=sat.to(torch.float64))
        with torch.no_grad():
            traj, lb = evaluate_loss(setup, weights)
        c = sub.clearance(traj.p, traj.t).min(dim=0).values
        total += float(lb.total)
        n_in += int(entered(c).sum())
        worst = min(worst, float(c.min()))
    return {"objective": total, "entered": n_in, "min_clearance_m": worst}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--checkpoint", default="pretrained/otter.ckpt")
    parser.add_argument("--a", type=float, nargs="*", default=[0.001, 0.5, 1.055, 2.0, 3.228])
    parser.add_argument("--count", type=int, default=1000)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    cfg = report_config("otter", args.count, ReportSettings(compile=False), 0.1, 90.0)
    out = {"learned": score(load_saturation(args.checkpoint), args.count)}
    for a in args.a:
        out[f"tanh a={a:g}"] = score(tanh_saturation(cfg, a), args.count)
    sys.stdout.write(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
