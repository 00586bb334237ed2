"""Compare a trained σ_φ with tanh(B/a) on a grid of a, on the same scenarios and loss.

Command line (prints a table, or JSON with ``json=true``; ``--help`` lists the options)::

    python -m safeguard_nn.studies.tanh_grid checkpoint=pretrained/otter.ckpt \\
        a=[2,3,4,5,6,7,8,9,10,12] [hydra overrides...]

The overrides select the scenario set, vehicle, loss etc. exactly as for ``train.py``
(default: the paper's training set with the default loss).
"""

from __future__ import annotations

import json
import logging
import sys
from dataclasses import dataclass
from typing import Any

import torch

from safeguard_nn.assembly.build import build_loss_weights, build_setup, tanh_saturation
from safeguard_nn.common.options import option, parse_options
from safeguard_nn.config.composition import CONF_DIR, compose, to_typed
from safeguard_nn.config.schema import RunConfig
from safeguard_nn.geometry.obstacles import entered
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.scoring.loss import evaluate_loss

log = logging.getLogger(__name__)

__all__ = ["compare", "score"]


def score(cfg: RunConfig, saturation: Saturation) -> dict[str, float]:
    """Total loss, its parts, min clearance and entries of ``saturation`` on ``cfg``'s scenarios."""
    setup = build_setup(cfg, saturation=saturation.to(torch.float64))
    with torch.no_grad():
        traj, lb = evaluate_loss(setup, build_loss_weights(cfg))
    clear = setup.scenarios.clearance(traj.p, traj.t).min(dim=0).values
    return {
        "loss_total": float(lb.total),
        "loss_cross_track": float(lb.cross_track.sum()),
        "loss_turn_rate": float(lb.turn_rate.sum()),
        "loss_entry": float(lb.entry.sum()),
        "min_clearance_m": float(clear.min()),
        "entered": int(entered(clear).sum()),
    }


def compare(cfg: RunConfig, checkpoint: str, a_values: list[float]) -> list[dict[str, Any]]:
    """Rows for the trained model and for tanh(B/a) for every a (same cfg, same loss)."""
    rows: list[dict[str, Any]] = [{"variant": "learned", **score(cfg, load_saturation(checkpoint))}]
    for a in a_values:
        rows.append({"variant": f"tanh a={a:g}", "a": a, **score(cfg, tanh_saturation(cfg, a))})
    return rows


@dataclass
class TanhGridOptions:
    """The command line's options (``key=value``; ``--help``)."""

    checkpoint: str = option("pretrained/otter.ckpt", "the learned network")
    a: list[float] = option([2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 12.0], "tanh's a [m]")
    config_dir: str = option(str(CONF_DIR), "the Hydra config folder")
    json: bool = option(False, "print one JSON list instead")


def main(argv: list[str] | None = None) -> int:
    args, overrides = parse_options(
        TanhGridOptions,
        argv,
        "python -m safeguard_nn.studies.tanh_grid",
        (__doc__ or "").splitlines()[0],
        "conf/train.yaml",
    )
    cfg = to_typed(compose("train", overrides, args.config_dir))
    rows = compare(cfg, args.checkpoint, args.a)
    if args.json:
        sys.stdout.write(json.dumps(rows, indent=1) + "\n")
        return 0
    cols = ("loss", 12), ("cross", 12), ("turn", 10), ("entry", 10), ("clear m", 9), ("in", 4)
    lines = [f"{'variant':<14}" + "".join(f"{name:>{width}}" for name, width in cols)]
    for r in rows:
        lines.append(
            f"{r['variant']:<14}{r['loss_total']:>12.1f}{r['loss_cross_track']:>12.1f}"
            f"{r['loss_turn_rate']:>10.1f}{r['loss_entry']:>10.1f}"
            f"{r['min_clearance_m']:>9.3f}{r['entered']:>4d}"
        )
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
