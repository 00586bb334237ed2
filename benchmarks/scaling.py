"""Cost of one training iteration against the number of encounters (issue 17, "Speed").

For S = 81 (``scenario=paper_train``) and S = 256, 1,024 (``scenario=mixed_train`` with
``scenario.count = S − 81``), with today's defaults (``safeguard=otter``, the fused engine),
measures as medians over ``--repeats`` after one warm-up:

* ``forward_s``: the no-grad simulation of the S scenarios;
* ``train_iteration_s``: forward + loss + backward (what one training iteration costs);
* ``backward_s``: their difference (the fused engine's discrete adjoint and the loss);
* ``redraw_s`` (mixed sets): drawing the iteration's random encounters and copying them into
  the compiled closed loop (:func:`safeguard_nn.assembly.schedule.redraw`).

The first call of each S compiles the AOTInductor packages for its shape (not timed; cached).

Usage::

    python benchmarks/scaling.py --json              # 81, 256, 1024
    python benchmarks/scaling.py --counts 81 256     # a subset
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench import compose_cfg, forward, timed, train_iteration

from safeguard_nn.assembly.build import build_setup
from safeguard_nn.assembly.schedule import redraw, scenario_schedule

log = logging.getLogger("scaling")


def measure(count: int, repeats: int, extra: list[str]) -> dict[str, Any]:
    """The figures of the module docstring for ``count`` scenarios."""
    over = ["scenario=paper_train"] if count == 81 else ["scenario=mixed_train"]
    if count != 81:
        over.append(f"scenario.count={count - 81}")
    cfg = compose_cfg([*over, *extra])
    t0 = time.perf_counter()
    setup = build_setup(cfg)
    train_iteration(setup, cfg)  # compiles (or loads) the packages of this shape
    startup = time.perf_counter() - t0
    fwd, _ = timed(lambda: forward(setup), repeats)
    it, _ = timed(lambda: train_iteration(setup, cfg), repeats)
    row: dict[str, Any] = {
        "scenarios": len(setup.scenarios),
        "startup_s": startup,
        "forward_s": fwd,
        "train_iteration_s": it,
        "backward_s": it - fwd,
        "train_iteration_per_scenario_ms": 1e3 * it / len(setup.scenarios),
    }
    schedule = scenario_schedule(cfg)
    if schedule is not None:
        row["redraw_s"], _ = timed(lambda: redraw(setup, schedule.draw(1)), repeats, 0)
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train.yaml")
    ap.add_argument("--counts", type=int, nargs="+", default=[81, 256, 1024])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    if args.threads:
        torch.set_num_threads(args.threads)
    rows = []
    for n in args.counts:
        rows.append(measure(n, args.repeats, list(args.overrides)))
        log.info("%s", rows[-1])
    out = {"threads": torch.get_num_threads(), "torch": torch.__version__, "rows": rows}
    sys.stdout.write(json.dumps(out, indent=1) + "\n" if args.json else f"{out}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
