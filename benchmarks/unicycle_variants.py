"""Where the time of ``unicycle_10k_s`` goes: the solve under variants that are measurements,
not settings (docs/benchmarks.md, "What is still missed").

Times the fused solver alone (no trajectory assembly) on the bench's 10,000 random unicycle
encounters over 60 s, medians of ``--repeats`` after a warm-up, for:

* ``default``: the project's defaults (neural σ, float64; since issue 33 the safeguard on discs
  enlarged by the rk4 step's discrete-time margin, ``safeguard=unicycle``);
* ``paper_law``: ``safeguard=paper`` (the same law on the true discs), so default − paper_law
  is the margin's cost;
* ``tanh``: ``saturation=tanh`` (eq. 20, no network), so default − tanh is the network's cost;
* ``net_float32``: the network's weights in float32, everything else float64.

The public API only: the all-float32 variant that docs/benchmarks.md records (2.8–2.9 s) relaxed
the fused engine's private grid check in-process and is no longer run (the engine refuses a
float32 time grid; ``sim.dtype=float32`` runs with torchdiffeq).

Usage::

    python benchmarks/unicycle_variants.py [--count 10000] [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import time
from pathlib import Path

import torch

from safeguard_nn.assembly.build import build_setup

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench import compose_cfg, unicycle_overrides  # the bench beside this file

log = logging.getLogger("unicycle_variants")


def solve_time(overrides: list[str], repeats: int, net_float32: bool = False) -> float:
    """Median wall time [s] of the fused solve of the composed setup."""
    setup = build_setup(compose_cfg(overrides))
    if setup.fused is None:
        raise RuntimeError(f"{overrides}: the fused engine does not apply")
    if net_float32:
        setup.saturation.to(torch.float32)
    times = []
    with torch.no_grad():
        setup.fused.solve_with_record(setup.x0, setup.t)  # compile or load, warm up
        for _ in range(repeats):
            t0 = time.perf_counter()
            setup.fused.solve_with_record(setup.x0, setup.t)
            times.append(time.perf_counter() - t0)
    log.info("%s%s: %s", overrides[-1], " (net float32)" if net_float32 else "", times)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--count", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(asctime)s %(message)s")
    base = [*unicycle_overrides(args.count), "logger=none"]
    res = {
        "count": args.count,
        "threads": torch.get_num_threads(),
        "default_s": solve_time(base, args.repeats),
        "paper_law_s": solve_time([*base, "safeguard=paper"], args.repeats),
        "tanh_s": solve_time([*base, "saturation=tanh"], args.repeats),
        "net_float32_s": solve_time(base, args.repeats, net_float32=True),
    }
    res["network_s"] = res["default_s"] - res["tanh_s"]
    res["margin_s"] = res["default_s"] - res["paper_law_s"]
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:16s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
