"""The CUDA path against the CPU (issue 20): one training iteration on both, and GPU timings.

1. ``agreement``: one Otter training iteration (the paper's 81 scenarios, float64, forward +
   loss + backward) on the CPU and on the GPU; the relative difference of the loss and of the
   gradient w.r.t. σ_φ's weights must be ≤ 1e-9. Both sides run the same scheme (torchdiffeq
   rk4 at the Otter's step); the GPU eagerly and, with ``sim.compile=true``, through
   torch.compile; the CPU's fused engine (the default there) is compared too.
2. ``timings``: 10,000 random unicycle encounters over 60 s (forward, as ``bench.py``'s
   ``unicycle_10k_s``) and Otter training iterations at 1,024 and 4,096 random encounters over
   the paper's 90 s horizon, as medians over ``--repeats`` after one warm-up (the warm-up holds
   torch.compile's compilation), with ``torch.cuda.synchronize`` around every timed call.

Without a GPU the script says so and, with ``--device cpu``, times the same workloads on the CPU
(the baseline the GPU figures are compared with). It never fails for want of a GPU unless
``--require-gpu`` is given (exit status 3).

Usage::

    python benchmarks/gpu_check.py --json                   # on a machine with a GPU
    python benchmarks/gpu_check.py --device cpu --json      # the CPU baseline
    python benchmarks/gpu_check.py --quick --device cpu     # small sizes: a smoke run
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from safeguard_nn.assembly.build import build_loss_weights, build_setup, uses_fused
from safeguard_nn.common.device import HOST
from safeguard_nn.config.composition import CONF_DIR, compose, to_typed
from safeguard_nn.config.schema import TrainConfig
from safeguard_nn.scoring.loss import evaluate_loss
from safeguard_nn.sim.solve import run_setup

log = logging.getLogger("gpu_check")

#: Largest relative difference of loss and gradient between the CPU and the GPU (float64).
TOLERANCE = 1e-9
UNAVAILABLE = "no CUDA device here: the CUDA path is unverified on a GPU"


def compose_cfg(overrides: list[str]) -> TrainConfig:
    """``conf/train.yaml`` with ``overrides``, typed, without TensorBoard or progress bar."""
    base = ["logger=none", "logger.progress=false", "sim.dtype=float64"]
    return to_typed(compose("train", [*base, *overrides], CONF_DIR), TrainConfig)


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def _timed(fn: Callable[[], Any], device: str, repeats: int) -> tuple[float, list[float]]:
    fn()  # warm-up: compilation, allocator, caches
    times = []
    for _ in range(repeats):
        _sync(device)
        t0 = time.perf_counter()
        fn()
        _sync(device)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def iteration(overrides: list[str]) -> tuple[float, Tensor, float]:
    """Loss, flattened gradient (on the host) and wall time [s] of one training iteration."""
    cfg = compose_cfg(overrides)
    setup = build_setup(cfg)
    _sync(str(cfg.device))
    t0 = time.perf_counter()
    _, lb = evaluate_loss(setup, build_loss_weights(cfg))
    lb.total.backward()
    _sync(str(cfg.device))
    wall = time.perf_counter() - t0
    grad = torch.cat(
        [p.grad.reshape(-1) for p in setup.saturation.parameters() if p.grad is not None]
    )
    return float(lb.total.detach()), grad.detach().to(HOST), wall


def _rel(a: float | Tensor, b: float | Tensor) -> float:
    if isinstance(a, Tensor) and isinstance(b, Tensor):
        return float((a - b).norm() / b.norm())
    return abs(float(a) - float(b)) / abs(float(b))


def agreement(device: str, quick: bool) -> dict[str, Any]:
    """CPU against ``device`` on one Otter training iteration (see the module docstring)."""
    base = ["vehicle=otter", "scenario=paper_train"]
    if quick:
        base += ["sim.horizon_s=10.0", "sim.samples=101"]
    same = ["sim.engine=torchdiffeq", "sim.compile=false"]
    ref_loss, ref_grad, ref_s = iteration([*base, *same, "device=cpu"])
    out: dict[str, Any] = {"reference": "cpu, torchdiffeq rk4, eager", "reference_s": ref_s}
    runs = {
        "fused_cpu": [*base, "device=cpu"],
        f"{device}_eager": [*base, *same, f"device={device}"],
        f"{device}_compiled": [
            *base,
            "sim.engine=torchdiffeq",
            "sim.compile=true",
            f"device={device}",
        ],
    }
    if device == "cpu":
        runs = {"fused_cpu": runs["fused_cpu"]}
    worst = 0.0
    for name, overrides in runs.items():
        loss, grad, wall = iteration(overrides)
        row = {"loss_rel": _rel(loss, ref_loss), "grad_rel": _rel(grad, ref_grad), "wall_s": wall}
        out[name] = row
        if not name.startswith("fused"):
            worst = max(worst, row["loss_rel"], row["grad_rel"])
    out["max_rel_difference"] = worst
    out["within_tolerance"] = bool(worst <= TOLERANCE)
    return out


def timings(device: str, repeats: int, quick: bool) -> dict[str, Any]:
    """Wall times of the unicycle batch and the Otter training iterations on ``device``."""
    out: dict[str, Any] = {}
    n_uni = 1_000 if quick else 10_000
    cfg = compose_cfg(
        [
            "vehicle=unicycle",
            "scenario=random_encounters",
            f"scenario.count={n_uni}",
            "sim.horizon_s=60.0",
            "sim.samples=601",
            f"device={device}",
        ]
    )
    setup = build_setup(cfg)

    def forward() -> None:
        with torch.no_grad():
            run_setup(setup)

    med, times = _timed(forward, device, repeats)
    out[f"unicycle_{n_uni}_forward_s"] = {"median": med, "times": times, "fused": uses_fused(cfg)}
    sizes = (64, 128) if quick else (1_024, 4_096)
    for n in sizes:
        overrides = [
            "vehicle=otter",
            "scenario=random_encounters",
            f"scenario.count={n}",
            f"device={device}",
        ]
        if quick:
            overrides += ["sim.horizon_s=10.0", "sim.samples=101"]
        ocfg = compose_cfg(overrides)
        osetup = build_setup(ocfg)
        weights = build_loss_weights(ocfg)

        def step(s: Any = osetup, w: Any = weights) -> None:
            for p in s.saturation.parameters():
                p.grad = None
            _, lb = evaluate_loss(s, w)
            lb.total.backward()

        med, times = _timed(step, device, repeats)
        out[f"otter_{n}_train_iteration_s"] = {
            "median": med,
            "times": times,
            "fused": uses_fused(ocfg),
            "per_encounter_ms": 1e3 * med / n,
        }
    if device.startswith("cuda"):
        out["peak_gpu_memory_gib"] = torch.cuda.max_memory_allocated() / 2**30
    return out


def machine(device: str) -> dict[str, Any]:
    """What ran the check."""
    info: dict[str, Any] = {
        "torch": torch.__version__,
        "python": platform.python_version(),
        "cpu": platform.processor() or platform.machine(),
        "threads": torch.get_num_threads(),
        "cuda_available": torch.cuda.is_available(),
    }
    if device.startswith("cuda"):
        info["gpu"] = torch.cuda.get_device_name()
        info["cuda"] = torch.version.cuda
    return info


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cuda", help="cuda (default), cuda:N or cpu")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="small sizes and horizons")
    ap.add_argument("--skip-timings", action="store_true")
    ap.add_argument("--require-gpu", action="store_true", help="exit 3 without a GPU")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--out", type=Path, help="also write the JSON here")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    device = str(args.device)
    result: dict[str, Any] = {"device": device, "quick": bool(args.quick)}
    if device.startswith("cuda") and not torch.cuda.is_available():
        log.warning(UNAVAILABLE)
        result |= {"verified": False, "statement": UNAVAILABLE, "machine": machine("cpu")}
        _emit(result, args)
        return 3 if args.require_gpu else 0
    result["machine"] = machine(device)
    result["agreement"] = agreement(device, bool(args.quick))
    if not args.skip_timings:
        result["timings"] = timings(device, int(args.repeats), bool(args.quick))
    result["verified"] = device.startswith("cuda") and result["agreement"]["within_tolerance"]
    _emit(result, args)
    ok = result["agreement"]["within_tolerance"] or device == "cpu"
    return 0 if ok else 1


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float as None (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def _emit(result: dict[str, Any], args: argparse.Namespace) -> None:
    text = json.dumps(_finite(result), indent=1, allow_nan=False)
    if args.out:
        args.out.write_text(text + "\n", encoding="utf-8")
    if args.json:
        sys.stdout.write(text + "\n")
    else:
        log.info("%s", text)


if __name__ == "__main__":
    sys.exit(main())
