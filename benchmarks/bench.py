"""Speed and accuracy benchmark of the paper's training problem (issue 6).

Composes ``conf/train.yaml`` with the project's defaults (plus any Hydra overrides given on the
command line) and measures, as medians over ``--repeats`` after one warm-up:

* ``forward_s``: simulate the 81 training scenarios without gradient;
* ``train_iteration_s``: forward + loss + backward through
  :func:`safeguard_nn.scoring.loss.evaluate_loss` with the NeuralSaturation;
* ``full_training_s``: estimated as start-up (build + compile + first call) + 130 iterations;
  with ``--full`` also ``full_training_measured_s``: ``python train.py`` timed end to end;
* ``unicycle_10k_s``: 10,000 random unicycle encounters over 60 s, forward; its accuracy
  (``unicycle_max_position_error_m`` ...) on the first ``--unicycle-accuracy-count`` of them
  against dopri5 at rtol = atol = 1e-9;
* ``propeller_train_iteration_s`` (and ``propeller_forward_s``, ``propeller_first_iteration_s``):
  the same with ``vehicle/actuators=propellers`` (``--no-propellers`` skips it);
* ``peak_rss_mb``: ``resource.getrusage`` ``ru_maxrss`` after the training measurements
  (``peak_rss_mb_whole_bench``: at the end, incl. the unicycles and the references).

Accuracy against a reference solution (float64): ``max_position_error_m`` at the output times
over all 81 scenarios (and without the exactly head-on starts, East = 0 m) and ``grad_cosine``
between the default and the reference gradient of the training loss w.r.t. the network weights.
The reference is torchdiffeq dopri5 at rtol = atol = 1e-9 if it finishes within
``--reference-timeout`` seconds, otherwise rk4 at ``--reference-step``; the ``reference`` key
says which was used.

Usage::

    python benchmarks/bench.py --json                 # defaults
    python benchmarks/bench.py --json sim.compile=false sim.step_s=0.05   # "before"
    python benchmarks/bench.py --quick                # smaller, human-readable
"""

from __future__ import annotations

import argparse
import getpass
import json
import logging
import math
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from safeguard_nn.assembly.build import build_loss_weights, build_setup, uses_fused
from safeguard_nn.config.composition import CONF_DIR, compose, to_typed
from safeguard_nn.config.schema import RunConfig, TrainConfig
from safeguard_nn.scoring.loss import evaluate_loss
from safeguard_nn.sim.setup import SimulationSetup, fused_cache_dir
from safeguard_nn.sim.solve import run_setup

log = logging.getLogger("bench")

ROOT = Path(__file__).resolve().parents[1]
#: Paper training iterations (optim=paper).
ITERATIONS = 130
#: Starts East = 0 m of the paper training set (index 9·i_force + 4).
HEAD_ON = tuple(9 * i + 4 for i in range(9))


class ReferenceTimeoutError(RuntimeError):
    """The adaptive reference solver exceeded its time budget."""


def compose_cfg(overrides: list[str]) -> TrainConfig:
    """``conf/train.yaml`` with ``overrides``, typed (as ``train.py`` composes it)."""
    return to_typed(compose("train", overrides, CONF_DIR), TrainConfig)


def _synchronize() -> None:
    """Wait for queued GPU work (``device=cuda``), so that the timings hold it."""
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        torch.cuda.synchronize()


def timed(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> tuple[float, list[float]]:
    """Median wall time of ``fn`` over ``repeats`` calls after ``warmup`` warm-up calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        _synchronize()
        t0 = time.perf_counter()
        fn()
        _synchronize()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def forward(setup: SimulationSetup) -> Tensor:
    """Positions (N, S, 2) of a no-grad simulation."""
    with torch.no_grad():
        return run_setup(setup).p


def train_iteration(setup: SimulationSetup, cfg: RunConfig) -> float:
    """One forward + loss + backward; returns the loss."""
    for p in setup.saturation.parameters():
        p.grad = None
    _, lb = evaluate_loss(setup, build_loss_weights(cfg))
    lb.total.backward()
    return float(lb.total.detach())


def gradient(setup: SimulationSetup, cfg: RunConfig) -> Tensor:
    """Flattened gradient of the training loss w.r.t. the saturation's parameters."""
    train_iteration(setup, cfg)
    return torch.cat(
        [p.grad.reshape(-1) for p in setup.saturation.parameters() if p.grad is not None]
    )


def with_budget(setup: SimulationSetup, budget_s: float) -> SimulationSetup:
    """``setup`` whose ODE function raises :class:`ReferenceTimeoutError` after ``budget_s``."""
    system = setup.system
    start = time.perf_counter()

    class Budgeted(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.inner = system

        def forward(self, t: Tensor, x: Tensor) -> Tensor:
            if time.perf_counter() - start > budget_s:
                raise ReferenceTimeoutError(f"dopri5 reference exceeded {budget_s:.0f} s")
            return system(t, x)

        def trajectory(self, t: Tensor, xs: Tensor) -> Any:
            return system.trajectory(t, xs)  # type: ignore[operator]

    setup.rhs = Budgeted()
    return setup


def reference_setup(
    cfg: RunConfig, method: str, step: float | None, compile_: bool
) -> SimulationSetup:
    """``cfg``'s problem with the reference solver (float64, same network weights).

    dopri5 runs with rtol = atol = 1e-9 and no fixed step; rk4 with step ``step`` [s].
    """
    sim = replace(
        cfg.sim,
        method=method,
        dtype="float64",
        compile=compile_,
        engine="torchdiffeq",  # the reference does not run the code under test
    )
    if method == "dopri5":
        sim = replace(sim, step_s=None, rtol=1e-9, atol=1e-9)
    else:
        sim = replace(sim, step_s=step)
    return build_setup(replace(cfg, sim=sim))


def _merge(base: list[str], extra: list[str]) -> list[str]:
    """``base`` without the keys that ``extra`` sets, then ``extra`` (Hydra overrides)."""
    keys = {e.lstrip("+").split("=")[0] for e in extra}
    return [b for b in base if b.lstrip("+").split("=")[0] not in keys] + extra


def accuracy(cfg: RunConfig, setup: SimulationSetup, args: argparse.Namespace) -> dict[str, Any]:
    """Position error and gradient cosine of ``setup`` against the reference solution."""
    out: dict[str, Any] = {}
    p_def = forward(setup).to(torch.float64)
    g_def = gradient(setup, cfg).to(torch.float64)
    state = {k: v.detach().clone() for k, v in setup.saturation.state_dict().items()}
    ref_name, p_ref = None, None
    if args.reference_timeout > 0:
        rs = reference_setup(cfg, "dopri5", None, args.reference_compile)
        rs.saturation.load_state_dict(state)
        try:
            t0 = time.perf_counter()
            p_ref = forward(with_budget(rs, args.reference_timeout))
            ref_name = "dopri5 rtol=atol=1e-9 float64"
            log.info("dopri5 reference took %.1f s", time.perf_counter() - t0)
        except ReferenceTimeoutError as err:
            log.warning("%s; falling back to rk4 h=%g s", err, args.reference_step)
    if p_ref is None:
        rs = reference_setup(cfg, "rk4", args.reference_step, args.reference_compile)
        rs.saturation.load_state_dict(state)
        t0 = time.perf_counter()
        p_ref = forward(rs)
        why = "exceeded its budget" if args.reference_timeout > 0 else "not tried"
        ref_name = f"rk4 h={args.reference_step} s float64 (dopri5 1e-9 {why})"
        log.info("rk4 reference took %.1f s", time.perf_counter() - t0)
    dist = torch.linalg.vector_norm(p_def - p_ref, dim=-1)  # (N, S)
    per_s = dist.max(dim=0).values
    keep = [i for i in range(per_s.numel()) if i not in HEAD_ON]
    out["reference"] = ref_name
    out["max_position_error_m"] = float(per_s.max())
    out["max_position_error_m_excluding_head_on"] = float(per_s[keep].max())
    # Gradient reference: rk4 at a small step through autograd (dopri5 1e-9 backward is too slow).
    gs = reference_setup(cfg, "rk4", args.reference_grad_step, args.reference_compile)
    gs.saturation.load_state_dict(state)
    t0 = time.perf_counter()
    g_ref = gradient(gs, cfg)
    log.info("gradient reference took %.1f s", time.perf_counter() - t0)
    out["grad_reference"] = f"rk4 h={args.reference_grad_step} s float64 through autograd"
    out["grad_cosine"] = float(
        torch.dot(g_def, g_ref) / (g_def.norm() * g_ref.norm()).clamp_min(1e-300)
    )
    out["grad_norm"] = float(g_def.norm())
    out["grad_norm_reference"] = float(g_ref.norm())
    return out


def unicycle(
    base: list[str], repeats: int, count: int, keep: int
) -> tuple[dict[str, Any], Tensor | None]:
    """Forward time of ``count`` random unicycle encounters over 60 s, and the positions
    (N, keep, 2) of the first ``keep`` of them from the last timed run (None for ``keep`` = 0)."""
    t0 = time.perf_counter()
    ucfg = compose_cfg(_merge(base, unicycle_overrides(count)))
    setup = build_setup(ucfg)
    build_s = time.perf_counter() - t0
    last: list[Tensor] = []

    def run() -> None:
        last[:] = [forward(setup)]  # kept for the accuracy check: no extra run

    med, times = timed(run, repeats)
    res = {
        "unicycle_10k_s" if count == 10_000 else f"unicycle_{count}_s": med,
        "unicycle_build_s": build_s,
        "unicycle_times_s": times,
        "unicycle_step_s": ucfg.sim.step_s,
        "unicycle_count": count,
    }
    return res, (last[0][:, :keep].clone() if keep > 0 else None)


def unicycle_overrides(count: int) -> list[str]:
    """Hydra overrides of the unicycle bench: ``count`` random encounters over 60 s."""
    return [
        "scenario=random_encounters",
        f"scenario.count={count}",
        "vehicle=unicycle",
        "sim.horizon_s=60.0",
        "sim.samples=601",
    ]


def unicycle_accuracy(base: list[str], p_def: Tensor, args: argparse.Namespace) -> dict[str, Any]:
    """Position error of the first encounters of the ``unicycle_10k_s`` run, ``p_def``
    (N, count, 2) [m] from the timed setup itself, against dopri5 at rtol = atol = 1e-9
    (float64) on the same encounters (random encounters are prefix-stable in ``count``): the
    maximum [m], the 99th percentile over encounters of each one's maximum [m], and how many
    encounters are more than 1 cm off."""
    count = int(p_def.shape[1])
    ucfg = compose_cfg(_merge(base, unicycle_overrides(count)))
    rs = reference_setup(ucfg, "dopri5", None, args.reference_compile)
    t0 = time.perf_counter()
    try:
        p_ref = forward(with_budget(rs, args.reference_timeout))
    except ReferenceTimeoutError as err:
        log.warning("unicycle accuracy not measured: %s", err)
        return {"unicycle_reference": f"not measured: {err}"}
    log.info("unicycle dopri5 reference took %.1f s", time.perf_counter() - t0)
    per = torch.linalg.vector_norm(p_def - p_ref, dim=-1).max(dim=0).values
    return {
        "unicycle_reference": "dopri5 rtol=atol=1e-9 float64",
        "unicycle_max_position_error_m": float(per.max()),
        "unicycle_p99_position_error_m": float(per.quantile(0.99)),
        "unicycle_over_1cm": int((per > 0.01).sum()),
        "unicycle_accuracy_count": count,
    }


def full_training(overrides: list[str], threads: int | None) -> dict[str, Any]:
    """Wall time of ``python train.py`` (default schedule) in a fresh process, start-up included.

    The run goes to a temporary folder with ``logger=none``; Inductor's on-disk compile cache
    is whatever this machine has (``full_training_cache`` says so), so the first ever run on a
    machine is slower by the compile time (``first_iteration_s`` of a cold process).
    """
    extra = [f"torch_threads={threads}"] if threads else []
    aoti_before = len(list(fused_cache_dir().glob("*.pt2")))
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            str(ROOT / "train.py"),
            *overrides,
            *extra,
            "logger=none",
            f"hydra.run.dir={tmp}",
        ]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
    if done.returncode != 0:
        log.error("train.py failed (%d): %s", done.returncode, done.stderr[-2000:])
        return {"full_training_measured_s": math.nan, "full_training_returncode": done.returncode}
    cache = Path(tempfile.gettempdir()) / f"torchinductor_{getpass.getuser()}"
    return {
        "full_training_measured_s": wall,
        "full_training_command": " ".join(cmd[1:-1]),
        "full_training_cache": "warm" if cache.exists() else "cold",
        "full_training_aoti_cache": f"{aoti_before} packages in {fused_cache_dir()} before the run",
    }


def propellers(base: list[str], repeats: int, warmup: int) -> dict[str, Any]:
    """``propeller_*``: the same problem with ``vehicle/actuators=propellers`` (docs/propellers.md):
    build, first iteration (compile), forward and training iteration [s]."""
    cfg = compose_cfg([*base, "vehicle/actuators=propellers"])
    t0 = time.perf_counter()
    setup = build_setup(cfg)
    out: dict[str, Any] = {"propeller_build_s": time.perf_counter() - t0}
    t1 = time.perf_counter()
    train_iteration(setup, cfg)
    out["propeller_first_iteration_s"] = time.perf_counter() - t1
    out["propeller_forward_s"], _ = timed(lambda: forward(setup), repeats, warmup)
    out["propeller_train_iteration_s"], out["propeller_train_iteration_times_s"] = timed(
        lambda: train_iteration(setup, cfg), repeats, warmup
    )
    log.info("propellers: train iteration %.3f s", out["propeller_train_iteration_s"])
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print a report (or one JSON object with ``--json``)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train.yaml")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1, help="warm-up calls before the repeats")
    ap.add_argument("--quick", action="store_true", help="1 repeat, 1000 unicycles, no dopri5")
    ap.add_argument(
        "--threads", type=int, default=None, help="torch.set_num_threads (default: keep)"
    )
    ap.add_argument(
        "--full",
        action="store_true",
        help="also measure a whole default training run (python train.py in a fresh process)",
    )
    ap.add_argument("--no-accuracy", action="store_true")
    ap.add_argument(
        "--no-propellers", action="store_true", help="skip the vehicle/actuators=propellers times"
    )
    ap.add_argument("--no-unicycle", action="store_true")
    ap.add_argument(
        "--unicycle-accuracy-count",
        type=int,
        default=500,
        help="unicycle encounters checked against dopri5 (the first of the timed run's)",
    )
    ap.add_argument("--reference-timeout", type=float, default=600.0, help="dopri5 budget [s]")
    ap.add_argument("--reference-step", type=float, default=0.005, help="rk4 fallback step [s]")
    ap.add_argument("--reference-grad-step", type=float, default=0.025)
    ap.add_argument(
        "--reference-compile",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="torch.compile the rk4 references' right-hand side (same maths, faster); the "
        "budgeted dopri5 references always run uncompiled",
    )
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(asctime)s %(message)s")
    if args.quick:
        args.repeats = 1
        args.reference_timeout = 0.0
    if args.threads:
        torch.set_num_threads(args.threads)
    base = [*args.overrides, "logger=none"]
    cfg = compose_cfg(base)
    torch.manual_seed(int(cfg.seed))
    res: dict[str, Any] = {
        "settings": {
            "method": str(cfg.sim.method),
            "step_s": cfg.sim.step_s,
            "horizon_s": float(cfg.sim.horizon_s),
            "samples": int(cfg.sim.samples),
            "dtype": str(cfg.sim.dtype),
            "compile": bool(cfg.sim.compile),
            "engine": "fused" if uses_fused(cfg) else "torchdiffeq",
            "adjoint": bool(cfg.sim.adjoint),
            "threads": torch.get_num_threads(),
            "torch": torch.__version__,
            "overrides": list(args.overrides),
            "repeats": args.repeats,
            "warmup": args.warmup,
        }
    }
    t0 = time.perf_counter()
    setup = build_setup(cfg)
    res["build_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    train_iteration(setup, cfg)  # first call: compiles forward and backward graphs
    res["first_iteration_s"] = time.perf_counter() - t1
    log.info("build %.1f s, first iteration %.1f s", res["build_s"], res["first_iteration_s"])
    res["forward_s"], res["forward_times_s"] = timed(
        lambda: forward(setup), args.repeats, args.warmup
    )
    log.info("forward %.3f s", res["forward_s"])
    res["train_iteration_s"], res["train_iteration_times_s"] = timed(
        lambda: train_iteration(setup, cfg), args.repeats, args.warmup
    )
    log.info("train iteration %.3f s", res["train_iteration_s"])
    startup = res["build_s"] + res["first_iteration_s"]
    res["full_training_s"] = startup + ITERATIONS * res["train_iteration_s"]
    res["full_training_estimate"] = "build + first iteration (compile) + 130 x train_iteration_s"
    res["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if args.full:
        res.update(full_training(args.overrides, args.threads))
    p_uni = None
    if not args.no_unicycle:
        checked = not args.no_accuracy and args.reference_timeout > 0
        keep = args.unicycle_accuracy_count if checked else 0
        uni, p_uni = unicycle(base, args.repeats, 1000 if args.quick else 10_000, keep)
        res.update(uni)
        log.info("unicycle %s", uni)
    if not args.no_accuracy:
        res.update(accuracy(cfg, setup, args))
        if p_uni is not None:
            res.update(unicycle_accuracy(base, p_uni, args))
        elif not args.no_unicycle:
            res["unicycle_reference"] = "not tried (--reference-timeout <= 0)"
    if not args.no_propellers:  # last: its compile and memory do not touch the figures above
        res.update(propellers(base, args.repeats, args.warmup))
    res["peak_rss_mb_whole_bench"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    res["total_bench_s"] = time.perf_counter() - t0
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:42s} {v}")
    return 0 if all(math.isfinite(v) for v in res.values() if isinstance(v, float)) else 1


if __name__ == "__main__":
    sys.exit(main())
