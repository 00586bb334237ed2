"""The unicycle's moving encounters *outside* the theorem's hypotheses, shown.

``python -m safeguard_nn.studies.moving_figure out=docs/moving`` simulates, with the first
fresh network of :class:`~safeguard_nn.studies.moving.MovingSettings` (7 inputs), the encounters
of the moving study's unicycle set where (M1) or (M2) fails (docs/moving_obstacles.md), and
writes ``outside.png`` (up to ``--count`` entering ones, one panel each: the path, the
trajectory, every obstacle's track with its disc at t = 0 (dashed) and at the moment of the
deepest entry (solid), and which hypothesis fails) and ``outside.json`` (every outside
encounter: index, label, which hypothesis fails, minimum clearance, whether it enters, whether
the law met no feasible threshold).
"""

from __future__ import annotations

import io
import json
import logging
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from safeguard_nn.assembly.build import build_scenarios, build_setup
from safeguard_nn.common.device import HOST
from safeguard_nn.common.files import atomic_write_bytes, atomic_write_text
from safeguard_nn.common.options import option, parse_options
from safeguard_nn.geometry.obstacles import entered
from safeguard_nn.saturation.laws import NeuralSaturation
from safeguard_nn.scoring.existence import disjoint_discs, slower_obstacles
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.studies.moving import MovingSettings
from safeguard_nn.studies.safety_report import report_config

log = logging.getLogger(__name__)

__all__ = ["outside_encounters"]


def outside_encounters(s: MovingSettings, count: int = 8) -> tuple[dict[str, Any], Figure]:
    """The outside encounters' figures (module docstring) and the figure."""
    extra = ["saturation.inputs=moving"]
    cfg = report_config(
        "unicycle", s.unicycle_count, s.report(s.unicycle_speeds_mps, extra),
        s.unicycle_step_s, s.unicycle_horizon_s,
    )  # fmt: skip
    sc = build_scenarios(cfg)
    slower = slower_obstacles(sc).numpy()
    disjoint = disjoint_discs(sc, s.unicycle_horizon_s).numpy()
    idx = np.flatnonzero(~(slower & disjoint)).tolist()
    sub = sc.subset(idx)
    sat = NeuralSaturation(seed=int(s.fresh_seeds[0]), inputs="moving").double()
    with torch.no_grad():
        traj = run_setup(build_setup(cfg, scenarios=sub, saturation=sat)).to(HOST)
    c = sub.clearance(traj.p, traj.t)  # (N, M)
    low = c.min(dim=0)
    bad = traj.diagnostics["infeasible"].any(dim=0)
    rows: list[dict[str, Any]] = [
        {
            "index": i,
            "label": sc.labels[i],
            "M1 slower": bool(slower[i]),
            "M2 disjoint": bool(disjoint[i]),
            "min_clearance_m": float(low.values[j]),
            "entered": bool(entered(low.values[j : j + 1])[0]),
            "no_solution": bool(bad[j]),
        }
        for j, i in enumerate(idx)
    ]
    shown = [j for j, r in enumerate(rows) if r["entered"]][:count]
    ref = sub.path.evaluate(traj.theta)[0].numpy()  # (N, M, 2) the path points p_r(θ)
    cols = 4
    lines = max(1, -(-len(shown) // cols))
    fig = Figure(figsize=(4 * cols, 4 * lines))
    FigureCanvasAgg(fig)
    for n, j in enumerate(shown):
        ax = fig.add_subplot(lines, cols, n + 1)
        p = traj.p[:, j].numpy()
        k = int(low.indices[j])
        ax.plot(ref[:, j, 1], ref[:, j, 0], "--", color="0.5", lw=0.7)
        ax.plot(p[:, 1], p[:, 0], color="tab:blue", lw=1.2)
        ax.plot(p[k, 1], p[k, 0], "x", color="tab:red")
        t = traj.t.numpy()
        for (cn, ce, r), (wn, we) in zip(
            sub.obstacles[j].tolist(), sub.obstacle_velocity[j].tolist(), strict=True
        ):
            ax.plot([ce, ce + t[-1] * we], [cn, cn + t[-1] * wn], ":", color="tab:red", lw=0.8)
            ax.add_patch(Circle((ce, cn), r, fill=False, ls="--", color="0.4", lw=0.7))
            at = (ce + t[k] * we, cn + t[k] * wn)
            ax.add_patch(Circle(at, r, fill=False, color="tab:red", lw=1.0))
        why = [
            h for h, ok in (("M1", rows[j]["M1 slower"]), ("M2", rows[j]["M2 disjoint"])) if not ok
        ]
        ax.set_title(
            f"{rows[j]['label']}: {' and '.join(why)} fail, clearance "
            f"{rows[j]['min_clearance_m']:.2f} m",
            fontsize="small",
        )
        ax.set_aspect("equal")
        ax.set_xlabel("East [m]")
        ax.set_ylabel("North [m]")
    entries = [bool(r["entered"]) for r in rows]
    m1 = [not r["M1 slower"] for r in rows]
    only_m2 = [bool(r["M1 slower"]) and not r["M2 disjoint"] for r in rows]
    fig.suptitle(
        f"Unicycle, moving obstacles outside the hypotheses: {sum(entries)} "
        f"of {len(rows)} enter (fresh seed {s.fresh_seeds[0]}, 7 inputs)"
    )
    summary = {
        "encounters": len(sc),
        "outside": len(rows),
        "entries": sum(entries),
        "entries where M1 fails": sum(e and f for e, f in zip(entries, m1, strict=True)),
        "entries where only M2 fails": sum(e and f for e, f in zip(entries, only_m2, strict=True)),
        "no_solution": sum(bool(r["no_solution"]) for r in rows),
        "shown": [rows[j]["index"] for j in shown],
        "rows": rows,
    }
    return summary, fig


@dataclass
class MovingFigureOptions:
    """The command line's options (``key=value``; ``--help``)."""

    out: str = option("docs/moving", "output folder")
    count: int = option(8, "entering encounters shown")
    threads: int = option(1, "torch threads")


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m safeguard_nn.studies.moving_figure out=DIR``."""
    a, _ = parse_options(
        MovingFigureOptions,
        argv,
        "python -m safeguard_nn.studies.moving_figure",
        (__doc__ or "").splitlines()[0],
    )
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    torch.set_num_threads(max(1, a.threads))
    summary, fig = outside_encounters(MovingSettings(), a.count)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "outside.json", json.dumps(summary, indent=1) + "\n")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic_write_bytes(out / "outside.png", buf.getvalue())
    log.info("wrote %s and %s", out / "outside.json", out / "outside.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
