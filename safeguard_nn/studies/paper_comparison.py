"""The paper's comparison (Figs. 5–6): the learned σ_φ against ten safe values of a in tanh(B/a).

For one steady surge speed (3.5 m/s: Fig. 5, 2.2 m/s: Fig. 6) on the paper's evaluation set (the
nine training starts at that speed, Otter):

1. :func:`find_a_min` bisects a of tanh(B/a) for the smallest a with which no scenario enters
   the obstacle. The minimum clearance (true radius, all scenarios) grows with a (a larger a
   keeps σ(B) nearer 0 for B < 0, so the safeguard turns away earlier). The bisection keeps a
   bracket [a_lo, a_hi] with clearance(a_lo) < 0 ≤ clearance(a_hi) and stops when
   clearance(a_hi) ∈ [0, ``clearance_tol_m``] (1 cm) or a_hi − a_lo < ``a_tol_m`` (1 mm);
   a_min = a_hi, so a_min is always a safe value. The search is the package's one bisection,
   :func:`safeguard_nn.studies.bisection.smallest_safe`; :func:`tanh_a_min` runs it on a
   config and a scenario set (also for the bend set of
   :mod:`~safeguard_nn.studies.currents_and_bends`).
2. Ten values from a_min upwards with the spacing ``a_k = a_min·(1 + k·step)``, k = 0 … 9,
   ``step = 0.25`` by default (a_min … 3.25·a_min).
3. Every tanh variant and the learned σ are simulated on the same scenarios and scored with
   :mod:`safeguard_nn.scoring.metrics`.

Command line (writes ``comparison_<speed>.json``, ``.md``, ``.png``, ``.pdf`` into ``out``)::

    python -m safeguard_nn.studies.paper_comparison speed=3.5 out=docs/figures

Extra Hydra overrides of ``conf/evaluate.yaml`` may follow (``sim.horizon_s=60`` ...).
"""

from __future__ import annotations

import io
import json
import logging
import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import torch

from safeguard_nn.assembly.build import (
    a_min_time,
    build_loss_weights,
    build_scenarios,
    build_setup,
    tanh_saturation,
)
from safeguard_nn.common.device import HOST
from safeguard_nn.common.files import atomic_write_bytes, atomic_write_text
from safeguard_nn.common.options import option, parse_options
from safeguard_nn.common.summary import files_summary
from safeguard_nn.common.tables import fmt, markdown_table
from safeguard_nn.config.composition import CONF_DIR, compose, to_typed
from safeguard_nn.config.safeguard_kinds import safeguard_floor
from safeguard_nn.config.schema import EvaluateConfig, RunConfig
from safeguard_nn.config.vehicle_kinds import OtterConfig
from safeguard_nn.evaluation.evaluator import trajectory_arrays
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import A_FLOOR_MIN_M, Saturation, TanhSaturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.metrics import scenario_metrics, summarize
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.studies.bisection import smallest_safe
from safeguard_nn.studies.figures import figure_comparison
from safeguard_nn.studies.results import ComparisonResult, VariantResult

log = logging.getLogger(__name__)

__all__ = [
    "FLOOR_LAW_A_M",
    "ComparisonResult",
    "VariantResult",
    "a_values",
    "comparison_config",
    "comparison_table",
    "find_a_min",
    "paper_comparison",
    "save_comparison",
    "simulate_variant",
    "tanh_a_min",
    "tanh_values",
]


def comparison_config(
    speed_mps: float, overrides: Sequence[str] = (), config_dir: str | Path = CONF_DIR
) -> EvaluateConfig:
    """``conf/evaluate.yaml`` on the paper's evaluation set at ``speed_mps`` [m/s], eager, typed."""
    base = [
        "scenario=paper_eval_3_5",
        f"scenario.speed_mps={float(speed_mps)}",
        "sim.compile=false",
        "logger.tensorboard=false",
        "logger.progress=false",
    ]
    return to_typed(compose("evaluate", [*base, *overrides], config_dir), EvaluateConfig)


def simulate_variant(
    cfg: RunConfig, scenarios: ScenarioSet, saturation: Saturation, name: str
) -> VariantResult:
    """Simulate ``saturation`` on ``scenarios`` and summarise it as one table row.

    Row keys: ``variant``, ``a`` (m, None for the learned σ), ``loss_total`` (𝓛 of eq. 28, summed
    over scenarios), ``objective_total`` (the whole-encounter objective, summed;
    :mod:`safeguard_nn.scoring.encounter`), ``return_after_cpa_s`` (the latest over the scenarios of
    the trajectory-only return time, s; None if one never returned), ``extra_path_length_m`` (the
    largest extra path length, m), ``max_abs_cross_track_m`` (max over scenarios and time),
    ``return_time_s`` (the latest return time over the scenarios that returned, s; None if none
    did), ``returned`` (how many), ``min_clearance_m`` (min over scenarios, m), ``entered`` (count),
    ``max_abs_turn_rate_deg_s`` (°/s).
    """
    setup = build_setup(cfg, scenarios=scenarios, saturation=saturation.to(torch.float64))
    with torch.no_grad():
        traj = run_setup(setup).to(HOST)
    arrays = trajectory_arrays(traj, setup.scenarios.to(device=HOST), cfg.vehicle.name)
    s = summarize(scenario_metrics(arrays, build_loss_weights(cfg)))
    a = float(saturation.a) if isinstance(saturation, TanhSaturation) else None
    row = {
        "variant": name,
        "a": a,
        "loss_total": s["loss_sum"]["total"],
        "objective_total": s.get("objective_sum", {}).get("total"),
        "return_after_cpa_s": s["return_after_cpa_s"]["max"],
        "extra_path_length_m": s["extra_path_length_m"]["max"],
        "max_abs_cross_track_m": s["max_abs_cross_track_m"]["max"],
        "return_time_s": s["return_time_s"]["max"],
        "returned": s["returned_count"],
        "min_clearance_m": s["min_clearance_m"]["min"],
        "entered": s["entered_count"],
        "max_abs_turn_rate_deg_s": s["max_abs_turn_rate_deg_s"]["max"],
        "scenarios": s["scenarios"],
    }
    log.info(
        "%s: min clearance %.3f m, %d/%d entered",
        name,
        row["min_clearance_m"],
        row["entered"],
        row["scenarios"],
    )
    return VariantResult(row, arrays)


def find_a_min(
    clearance: Callable[[float], float],
    a_lo: float = 0.25,
    a_hi: float = 8.0,
    clearance_tol_m: float = 0.01,
    a_tol_m: float = 1e-3,
    max_evaluations: int = 60,
) -> tuple[float, list[dict[str, float]]]:
    """Smallest a [m] with ``clearance(a) ≥ 0`` by bisection (see the module docstring).

    Args:
        clearance: a [m] → minimum clearance over all scenarios [m], non-decreasing in a.
        a_lo, a_hi: initial bracket [m]; a_hi is doubled while unsafe, a_lo halved while safe.
        clearance_tol_m: stop when clearance(a_hi) ∈ [0, clearance_tol_m] [m].
        a_tol_m: stop when a_hi − a_lo < a_tol_m [m].
        max_evaluations: bound on the calls of ``clearance``.

    Returns:
        ``(a_min, history)``: a_min is the upper end of the final bracket (a safe value) and
        history lists every evaluation as ``{"a": ..., "min_clearance_m": ...}``.

    Raises:
        RuntimeError: no safe a found within ``max_evaluations``.
    """
    search = smallest_safe(
        lambda a: float(clearance(a)),
        lambda c: c >= 0,  # NaN is unsafe
        a_lo,
        a_hi,
        a_tol_m,
        good_enough=lambda c: c <= clearance_tol_m,
        max_evaluations=max_evaluations,
        name="find_a_min",
    )
    assert search.value is not None  # smallest_safe always ends on a safe value
    return search.value, [{"a": a, "min_clearance_m": c} for a, c in search.history]


def tanh_a_min(
    cfg: RunConfig,
    scenarios: ScenarioSet,
    bracket: tuple[float, float] = (1.0, 8.0),
    clearance_tol_m: float = 0.01,
    a_tol_m: float = 1e-3,
) -> tuple[float, list[dict[str, float]]]:
    """:func:`find_a_min` of tanh(B/a) on ``scenarios`` (clearances of :func:`simulate_variant`).

    Under a slope floor (``safeguard=otter``, ``otter_speed``: the slope parameter is
    max(a, a_lo(y)), :func:`a_min_time`) a → 0 is the floor law itself; the search then first tries
    :data:`FLOOR_LAW_A_M` and returns it if it is safe.
    """

    def clearance(a: float) -> float:
        row = simulate_variant(cfg, scenarios, tanh_saturation(cfg, a), f"tanh a={a:.4g}").row
        return math.nan if row["min_clearance_m"] is None else float(row["min_clearance_m"])

    if a_min_time(cfg) > 0:
        c = clearance(FLOOR_LAW_A_M)
        if c >= 0:
            return FLOOR_LAW_A_M, [{"a": FLOOR_LAW_A_M, "min_clearance_m": c}]
        bracket = (FLOOR_LAW_A_M, bracket[1])

    return find_a_min(clearance, *bracket, clearance_tol_m, a_tol_m)


#: a of "the floor law" under a speed floor: max(a, T_a·U) = T_a·U for every U ≥ 1e-3 / T_a.
FLOOR_LAW_A_M = 1e-3


def tanh_values(
    cfg: RunConfig, scenarios: ScenarioSet, a_min: float, count: int = 10, step: float = 0.25
) -> list[float]:
    """The a values of the comparison [m]: ``a_min·(1 + k·step)``, k = 0 … count−1; under a
    speed floor T_a (:func:`a_min_time`) with a_min below T_a·min U (U the scenarios' steady
    speeds), a_min then T_a·min U·(1 + k·step), k = 1 … count−1 (the values below the floor are
    one law). Under the approach floor (``safeguard.floor=approach``, whose floor is
    :data:`~safeguard_nn.saturation.laws.A_FLOOR_MIN_M` where the vessel does not approach) the
    values above a_min are geometric, max(0.3 m, a_min)·(1 + step)^k, k = 1 … count−1
    (``count=16``: up to 8.5 m from 0.3 m)."""
    if a_min_time(cfg) > 0 and safeguard_floor(cfg.safeguard).floor == "approach":
        base = max(A_FLOOR_MIN_M, a_min)  # above a_min: a safe a_min > 0.3 m starts the grid
        return [a_min] + [base * (1.0 + step) ** k for k in range(1, count)]
    floor = a_min_time(cfg) * float(scenarios.speed.min())
    if floor <= a_min:
        return a_values(a_min, count, step)
    return [a_min] + [floor * (1.0 + k * step) for k in range(1, count)]


def a_values(a_min: float, count: int = 10, step: float = 0.25) -> list[float]:
    """``a_min·(1 + k·step)`` for k = 0 … count−1 [m]."""
    return [a_min * (1.0 + k * step) for k in range(count)]


def paper_comparison(
    speed_mps: float,
    checkpoint: str | Path = "pretrained/otter.ckpt",
    overrides: Sequence[str] = (),
    count: int = 10,
    step: float = 0.25,
    clearance_tol_m: float = 0.01,
    a_tol_m: float = 1e-3,
    bracket: tuple[float, float] = (1.0, 8.0),
    scenarios: Sequence[int] | None = None,
) -> ComparisonResult:
    """Run the comparison of Figs. 5–6 at ``speed_mps`` [m/s] (see the module docstring).

    Args:
        speed_mps: steady surge speed of the evaluation set [m/s].
        checkpoint: the learned σ_φ.
        overrides: extra Hydra overrides of ``conf/evaluate.yaml`` (horizon, vehicle, ...).
        count, step: the a values ``a_min·(1 + k·step)``, k < count.
        clearance_tol_m, a_tol_m, bracket: bisection settings of :func:`find_a_min` [m].
        scenarios: indices of a subset of the nine scenarios (tests), default all.
    """
    cfg = comparison_config(speed_mps, overrides)
    sc = build_scenarios(cfg)
    if scenarios is not None:
        sc = sc.subset(list(scenarios))

    a_min, history = tanh_a_min(cfg, sc, bracket, clearance_tol_m, a_tol_m)
    values = tanh_values(cfg, sc, a_min, count, step)
    tanh = [simulate_variant(cfg, sc, tanh_saturation(cfg, a), f"tanh a={a:.4g} m") for a in values]
    learned = simulate_variant(cfg, sc, load_saturation(str(checkpoint)), "learned σ_φ")
    meta = {
        "speed_mps": speed_mps,
        "scenario_set": sc.name,
        "scenarios": len(sc),
        "vehicle": cfg.vehicle.name,
        "actuators": cfg.vehicle.actuators.kind if isinstance(cfg.vehicle, OtterConfig) else None,
        "speed_reached_mps": sorted({round(float(v), 4) for v in sc.speed}),
        "overrides": list(overrides),
        "horizon_s": float(cfg.sim.horizon_s),
        "checkpoint": str(checkpoint),
        "spacing": f"a_k = a_min*(1 + {step:g}*k), k = 0..{count - 1}",
        "clearance_tol_m": clearance_tol_m,
        "a_tol_m": a_tol_m,
    }
    return ComparisonResult(speed_mps, a_min, values, history, tanh, learned, meta)


#: The columns of :func:`comparison_table` (units in the header) and their alignment.
HEADER = (
    "variant",
    "a [m]",
    "total loss",
    "objective",
    "max abs cross-track [m]",
    "return time [s]",
    "return after CPA [s]",
    "extra path [m]",
    "min clearance [m]",
    "max abs turn rate [deg/s]",
    "entered",
)


def comparison_table(result: ComparisonResult) -> str:
    """The comparison as a Markdown table (one row per variant, units in the header)."""
    rows = [
        [
            r["variant"],
            fmt(r["a"], ".3f"),
            fmt(r["loss_total"], ".1f"),
            fmt(r["objective_total"], ".1f"),
            fmt(r["max_abs_cross_track_m"], ".2f"),
            fmt(r["return_time_s"], ".1f"),
            fmt(r["return_after_cpa_s"], ".1f"),
            fmt(r["extra_path_length_m"], ".2f"),
            fmt(r["min_clearance_m"], ".3f"),
            fmt(r["max_abs_turn_rate_deg_s"], ".2f"),
            f"{r['entered']}/{r['scenarios']}",
        ]
        for r in result.rows()
    ]
    return markdown_table(HEADER, "lrrrrrrrrrr", rows)


def _json(result: ComparisonResult) -> str:
    payload = {
        "meta": result.meta,
        "a_min": result.a_min,
        "a_values": result.a_values,
        "bisection": result.bisection,
        "rows": result.rows(),
    }
    return json.dumps(payload, indent=1, allow_nan=False) + "\n"


def save_comparison(result: ComparisonResult, out_dir: str | Path) -> dict[str, Path]:
    """Write ``comparison_<speed>.{json,md,png,pdf}`` into ``out_dir``; returns name → path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"comparison_{str(result.speed_mps).replace('.', '_')}"
    files = {k: out / f"{stem}.{k}" for k in ("json", "md", "png", "pdf")}
    atomic_write_text(files["json"], _json(result))
    atomic_write_text(files["md"], comparison_table(result))
    fig = figure_comparison(result)
    for kind in ("png", "pdf"):
        buf = io.BytesIO()
        fig.savefig(buf, format=kind, dpi=150, bbox_inches="tight")
        atomic_write_bytes(files[kind], buf.getvalue())
    plt.close(fig)
    return files


@dataclass
class ComparisonOptions:
    """The command line's options (``key=value``; ``--help``)."""

    speed: float = option(3.5, "steady surge speed [m/s]")
    checkpoint: str = option("pretrained/otter.ckpt", "the learned network")
    out: str = option("outputs/paper_comparison", "output folder")
    count: int = option(10, "number of a values")
    step: float = option(0.25, "a_k = a_min*(1 + step*k)")
    threads: int = option(0, "torch threads (0: up to 4)")


def main(argv: list[str] | None = None) -> int:
    args, overrides = parse_options(
        ComparisonOptions, argv, "safeguard-paper-comparison", (__doc__ or "").splitlines()[0]
    )
    torch.set_num_threads(args.threads or max(1, min(4, os.cpu_count() or 1)))
    result = paper_comparison(
        args.speed, args.checkpoint, overrides, count=args.count, step=args.step
    )
    files = save_comparison(result, args.out)
    sys.stdout.write(f"speed {args.speed:g} m/s: a_min = {result.a_min:.4f} m\n")
    sys.stdout.write(comparison_table(result))
    look = f"{files['md'].absolute()} (the table) and {files['png'].absolute()}"
    sys.stdout.write(files_summary(list(files.values()), look))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
