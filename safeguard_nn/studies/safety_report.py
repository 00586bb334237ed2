"""The safety report: random-encounter entries of the unicycle and the Otter, and the margin needed.

``python -m safeguard_nn.studies.safety_report out=docs/safety`` (docs/safety.md) writes
``report.json``, ``report.md`` and ``clearance_histogram.png`` (each atomically) with:

1. **Unicycle**: ``--unicycle-count`` (10,000) random encounters (``scenario=random_encounters``)
   with the shipped network (``checkpoint``) and with freshly initialised networks
   (``fresh_seeds``): entries (Theorem 2: none expected), minimum clearance. The up to
   ``--refine`` deepest sub-zero clearances are re-simulated at half the step to show that they
   are rk4 error (it shrinks as h⁴).
2. **Otter**: ``--otter-count`` (1,000) random encounters with currents up to ``--current``
   (0.5 m/s); the avoidability oracle's verdict (the unavoidable encounters listed), then one row
   per variant of :data:`~safeguard_nn.studies.safety_otter.DEFAULT_VARIANTS` (the paper's law
   with its model, the Otter safeguard with the default model, the Otter safeguard with the best
   safe tanh): entries among the avoidable and the unavoidable encounters, worst clearance,
   total loss (:mod:`safeguard_nn.studies.safety_otter`), and the five worst cases of the
   default variant.
3. **Margin**: for the paper's law with its model, the smallest ``guidance.safety_margin_m``
   (it inflates the radius used by the guidance only; clearances use the true radius) with zero
   entries among the avoidable encounters, by :func:`safeguard_nn.studies.safety.find_margin` on
   the encounters whose clearance at margin 0 is below ``--candidate`` m, verified on all the
   avoidable ones (encounters that enter at the found margin join the candidates and the search
   repeats, at most three rounds).

Every simulation goes through :func:`safeguard_nn.assembly.build.build_setup` and
:func:`safeguard_nn.sim.solve.run_setup` on ``conf/evaluate.yaml``, with one output sample per
integrator step (``sim.samples = T/h + 1``), so clearances are evaluated at every rk4 node.
"""

from __future__ import annotations

import logging
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import torch

from safeguard_nn.assembly.build import build_scenarios
from safeguard_nn.common.options import option, parse_options
from safeguard_nn.common.summary import files_summary
from safeguard_nn.config.composition import compose, to_typed
from safeguard_nn.config.schema import EvaluateConfig, RunConfig
from safeguard_nn.config.vehicle_kinds import OtterConfig, PropellerActuatorsConfig
from safeguard_nn.geometry.obstacles import ENTRY_TOLERANCE_M
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import NeuralSaturation, Saturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.studies.safety import (
    ClearanceResult,
    histogram,
    scenario_parameters,
    simulate_clearance,
    summary_stats,
    with_overrides,
)
from safeguard_nn.studies.safety_otter import (
    DEFAULT_VARIANTS,
    OtterVariant,
    avoidability_section,
    best_safe_tanh,
    margin_section,
    variant_row,
    variant_saturation,
)
from safeguard_nn.studies.safety_render import markdown_report, save_report

log = logging.getLogger(__name__)

__all__ = [
    "QUICK",
    "ReportSettings",
    "margin_section",
    "otter_sections",
    "report_config",
    "safety_report",
    "unicycle_section",
]


@dataclass(frozen=True)
class ReportSettings:
    """Sizes and solver settings of the report (SI units; defaults: the full report)."""

    unicycle_count: int = 10_000
    otter_count: int = 1_000
    fresh_seeds: tuple[int, ...] = (0, 1, 2)
    fresh_a_max_m: float = 10.0
    seed: int = 0
    current_speed_max: float = 0.5
    unicycle_horizon_s: float = 90.0
    unicycle_step_s: float = 0.02
    otter_horizon_s: float = 90.0
    otter_step_s: float = 0.1
    unicycle_chunk: int = 500
    otter_chunk: int = 250
    include_shipped_unicycle: bool = True
    margin_grid_m: tuple[float, ...] = (
        *(0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0),
        *(10.0, 12.0, 16.0, 24.0),
    )
    margin_tol_m: float = 0.01
    candidate_m: float = 1.0
    refine: int = 200
    checkpoint: str = "pretrained/otter.ckpt"
    compile: bool = True
    variants: tuple[OtterVariant, ...] = DEFAULT_VARIANTS
    margin: bool = True
    parts: tuple[str, ...] = ("otter", "unicycle")
    overrides: tuple[str, ...] = ()


#: ``quick=true``: small sets and short horizons (seconds to a minute, for tests and a first look).
QUICK = ReportSettings(
    unicycle_count=200,
    otter_count=24,
    fresh_seeds=(0,),
    unicycle_horizon_s=40.0,
    otter_horizon_s=40.0,
    margin_grid_m=(0.0, 1.0, 2.0, 4.0),
    margin_tol_m=0.05,
    refine=20,
    compile=False,
)


def report_config(
    vehicle: str, count: int, s: ReportSettings, step_s: float, horizon_s: float
) -> EvaluateConfig:
    """``conf/evaluate.yaml``: ``count`` random encounters of ``vehicle``, a sample per step."""
    current = s.current_speed_max if vehicle == "otter" else 0.0
    seed = s.seed if vehicle == "unicycle" else s.seed + 1
    base = [
        f"vehicle={vehicle}",
        "scenario=random_encounters",
        f"scenario.count={int(count)}",
        f"scenario.seed={int(seed)}",
        f"scenario.current_speed_max={current}",
        "checkpoint=null",
        "solver=rk4",
        f"sim.horizon_s={horizon_s}",
        f"sim.step_s={step_s}",
        f"sim.samples={round(horizon_s / step_s) + 1}",
        f"sim.compile={str(s.compile).lower()}",
        "logger.tensorboard=false",
        "logger.progress=false",
    ]
    return to_typed(compose("evaluate", [*base, *s.overrides]), EvaluateConfig)


def unicycle_section(
    s: ReportSettings,
    shipped: Saturation | None,
    on_row: Callable[[dict[str, Any], ClearanceResult], None] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, ClearanceResult]]:
    """One row per network (shipped, then fresh seeds) on the same unicycle set.

    ``on_row(row, result)`` is called after each network.
    """
    cfg = report_config("unicycle", s.unicycle_count, s, s.unicycle_step_s, s.unicycle_horizon_s)
    sc = build_scenarios(cfg)
    nets: list[tuple[str, Saturation]] = []
    if shipped is not None:
        nets.append((f"shipped {s.checkpoint}", shipped))
    for seed in s.fresh_seeds:
        net = NeuralSaturation(a_max=s.fresh_a_max_m, seed=int(seed)).to(torch.float64)
        nets.append((f"fresh seed={seed} a_max={s.fresh_a_max_m:g} m", net))
    rows, results = [], {}
    for name, sat in nets:
        log.info("unicycle: %s on %d encounters", name, len(sc))
        r = simulate_clearance(cfg, sc, sat, s.unicycle_chunk)
        row = {
            "network": name,
            **summary_stats(r),
            "refinement": _refine(s, cfg, sc, sat, r),
            "histogram": histogram(r.min_clearance_m),
        }
        rows.append(row)
        results[name] = r
        log.info(
            "unicycle %s: %d entries, min clearance %.3g m",
            name,
            r.entries,
            r.min_clearance_m.min(),
        )
        if on_row is not None:
            on_row(row, r)
    return rows, results


def _refine(
    s: ReportSettings, cfg: RunConfig, sc: ScenarioSet, sat: Saturation, r: ClearanceResult
) -> dict[str, Any] | None:
    """Re-simulate the deepest sub-zero clearances at h/2 (rk4 error shrinks ≈ 16×)."""
    neg = np.flatnonzero(r.min_clearance_m < 0)
    if neg.size == 0 or s.refine <= 0:
        return None
    idx = neg[np.argsort(r.min_clearance_m[neg])][: s.refine]
    h = s.unicycle_step_s / 2
    fine = with_overrides(
        cfg,
        sim__step_s=h,
        sim__samples=round(s.unicycle_horizon_s / h) + 1,
        sim__compile=False,
    )
    rf = simulate_clearance(fine, sc.subset(idx.tolist()), sat, s.unicycle_chunk)
    before = float(-r.min_clearance_m[idx].min())
    after = float(max(0.0, -rf.min_clearance_m.min()))
    return {
        "scenarios": len(idx),
        "step_s": h,
        "max_excursion_m": before,
        "max_excursion_half_step_m": after,
        "ratio": before / after if after > 0 else None,
        "entries_half_step": rf.entries,
    }


def _actuators_label(cfg: RunConfig) -> str:
    """How the Otter's forces were applied (``vehicle.actuators``), for the report's heading."""
    v = cfg.vehicle
    if not isinstance(v, OtterConfig) or not isinstance(v.actuators, PropellerActuatorsConfig):
        return "generalised forces"
    return f"propellers, {v.actuators.allocation} allocation"


def otter_sections(
    s: ReportSettings, payload: dict[str, Any], results: dict[str, ClearanceResult], step: Any
) -> None:
    """The Otter part (module docstring, 2–3) into ``payload``; ``step()`` after each piece."""
    base = report_config("otter", s.otter_count, s, s.otter_step_s, s.otter_horizon_s)
    sc = build_scenarios(base)
    log.info("otter: %d encounters, currents up to %g m/s", len(sc), s.current_speed_max)
    payload["avoidability"], verdict = avoidability_section(base, sc)
    payload["avoidability"]["actuators"] = _actuators_label(base)
    avoidable = verdict.avoidable.numpy()
    step()
    payload["otter_variants"] = []
    for k, v in enumerate(s.variants):
        vs = replace(s, overrides=(*s.overrides, *v.overrides))
        cfg = report_config("otter", s.otter_count, vs, s.otter_step_s, s.otter_horizon_s)
        log.info("otter: %s", v.label)
        sat = variant_saturation(v, cfg)
        if sat is None:
            a, r, payload["tanh_search"] = best_safe_tanh(cfg, sc, avoidable, s.otter_chunk)
            row = variant_row(v.label, r, avoidable, a)
        else:
            r = simulate_clearance(cfg, sc, sat, s.otter_chunk)
            row = variant_row(v.label, r, avoidable, None)
            if k == 1 or len(s.variants) == 1:  # the default variant: its worst five
                worst = np.argsort(r.min_clearance_m)[:5]
                row["worst"] = [scenario_parameters(sc, int(i), r) for i in worst]
        payload["otter_variants"].append(row)
        results[f"otter: {v.label}"] = r
        step()
        if k == 0 and s.margin and sat is not None:
            sub = sc.subset(np.flatnonzero(avoidable).tolist())
            base_r = ClearanceResult(
                r.min_clearance_m[avoidable], r.time_s[avoidable], r.passed[avoidable]
            )
            payload["margin"] = margin_section(s, cfg, sub, sat, base_r)
            payload["margin"]["variant"] = v.label
            step()


Progress = Callable[[dict[str, Any], dict[str, ClearanceResult]], object]


def safety_report(
    s: ReportSettings, progress: Progress | None = None
) -> tuple[dict[str, Any], dict[str, ClearanceResult]]:
    """Run the whole report; returns the JSON payload and the clearances (for the figure).

    Order: the Otter, the margin search, then the unicycle networks one by one. After each step
    ``progress(payload, results)`` (if given) receives the partial report (``meta.complete``
    false until the end), e.g. to save it.
    """
    t0 = time.perf_counter()
    shipped = load_saturation(s.checkpoint)
    meta: dict[str, Any] = {
        "settings": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(s).items()},
        "entry_definition": f"min over rk4 nodes of |p - p_o| - r_true < -{ENTRY_TOLERANCE_M:g} m",
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}, "
        f"{torch.get_num_threads()} thread(s)",
        "complete": False,
        "wall_s": 0.0,
    }
    payload: dict[str, Any] = {"meta": meta}
    results: dict[str, ClearanceResult] = {}

    def step() -> None:
        meta["wall_s"] = time.perf_counter() - t0
        if progress is not None:
            progress(payload, results)

    if "otter" in s.parts:
        otter_sections(s, payload, results, step)
    if "unicycle" not in s.parts:
        meta["complete"] = True
        step()
        return payload, results
    payload["unicycle"] = []

    def on_row(row: dict[str, Any], r: ClearanceResult) -> None:
        payload["unicycle"].append(row)
        results[f"unicycle: {row['network']}"] = r
        step()

    unicycle_section(s, shipped if s.include_shipped_unicycle else None, on_row)
    meta["complete"] = True
    step()
    return payload, results


@dataclass
class ReportOptions:
    """The command line's options (``key=value``; ``--help``); null: the settings' value."""

    out: str = option("docs/safety", "output folder")
    quick: bool = option(False, "small sets, short horizons, eager")
    unicycle_count: int | None = option(None, "unicycle encounters")
    otter_count: int | None = option(None, "Otter encounters")
    fresh_seeds: list[int] | None = option(None, "seeds of the fresh networks, e.g. [0,1,2]")
    seed: int | None = option(None, "random-encounter seed (the Otter uses seed + 1)")
    current: float | None = option(None, "Otter current speed max [m/s]")
    checkpoint: str | None = option(None, "the trained network of the report")
    refine: int | None = option(None, "unicycle sub-zero cases re-run at h/2")
    candidate: float | None = option(None, "margin-search candidates: clearance < m")
    compile: bool = option(True, "sim.compile")
    margin: bool = option(True, "the margin search (step 3)")
    threads: int = option(1, "torch threads")
    parts: list[str] | None = option(
        None, "sections, e.g. [otter] (null: both)", ("otter", "unicycle")
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: see the module docstring and docs/safety.md."""
    args, overrides = parse_options(
        ReportOptions, argv, "safeguard-safety-report", (__doc__ or "").splitlines()[0]
    )
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    torch.set_num_threads(max(1, args.threads))
    s = QUICK if args.quick else ReportSettings()
    given: dict[str, Any] = {
        "unicycle_count": args.unicycle_count,
        "otter_count": args.otter_count,
        "fresh_seeds": None if args.fresh_seeds is None else tuple(args.fresh_seeds),
        "seed": args.seed,
        "current_speed_max": args.current,
        "checkpoint": args.checkpoint,
        "refine": args.refine,
        "candidate_m": args.candidate,
        "compile": None if args.compile else False,
        "margin": None if args.margin else False,
        "overrides": tuple(overrides) or None,
        "parts": None if args.parts is None else tuple(args.parts),
    }
    s = replace(s, **{k: v for k, v in given.items() if v is not None})
    payload, _ = safety_report(s, lambda p, r: save_report(p, args.out))
    files = save_report(payload, args.out)
    sys.stdout.write(markdown_report(payload))
    md = files["report.md"].absolute()
    sys.stdout.write(files_summary(list(files.values()), f"{md} (the tables) and the histogram"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
