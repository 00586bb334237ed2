"""The Otter part of the safety report: avoidability, one row per guidance variant, best safe tanh.

On the report's random Otter set (:func:`~safeguard_nn.studies.safety_report.report_config`):

1. **Avoidability** (:func:`~safeguard_nn.scoring.avoidability.avoidability`): which encounters
   some admissible manoeuvre avoids; the others are listed (index, label, best clearance) and
   never dropped.
2. **Variants** (:data:`DEFAULT_VARIANTS`): the paper's law with its model
   (``safeguard=paper``), the Otter safeguard with the default model, and the Otter safeguard
   with tanh(B/a) at its best safe a. Each row: entries among the avoidable encounters, entries
   among the unavoidable ones, the worst clearance (avoidable / all), the total loss (25)–(28)
   summed over the avoidable encounters, and the largest course-tracking error within 1 m of a
   boundary (the hypothesis of Proposition 1, docs/otter_safety.md).
3. **Best safe tanh**: the smallest a with no entry among the avoidable encounters (bisection,
   :func:`~safeguard_nn.studies.paper_comparison.find_a_min`; under the safeguard's speed floor
   the floor law a → 0 first), then the values of
   :func:`~safeguard_nn.studies.paper_comparison.tanh_values` (k < 4); the best safe tanh is
   the safe one with the lowest total loss.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np
import torch
from numpy.typing import NDArray

from safeguard_nn.assembly.build import a_min_time, build_saturation, otter_parts, tanh_saturation
from safeguard_nn.config.replace import replace_path
from safeguard_nn.config.schema import RunConfig
from safeguard_nn.geometry.obstacles import entered
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.avoidability import Avoidability, avoidability
from safeguard_nn.studies.paper_comparison import FLOOR_LAW_A_M, find_a_min, tanh_values
from safeguard_nn.studies.safety import (
    ClearanceResult,
    count_entries,
    find_margin,
    histogram,
    simulate_clearance,
    summary_stats,
    with_overrides,
)

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_VARIANTS",
    "OtterVariant",
    "avoidability_section",
    "best_safe_tanh",
    "margin_section",
    "variant_row",
    "variant_saturation",
]


@dataclass(frozen=True)
class OtterVariant:
    """A guidance variant of the report.

    Attributes:
        label: row name.
        overrides: Hydra overrides of ``conf/evaluate.yaml`` (e.g. ``safeguard=paper``).
        checkpoint: the σ_φ network; None for tanh(B/a) at the best safe a (or, with
            ``fresh_seed``, a freshly initialised network).
        fresh_seed: a fresh network of the config's ``saturation`` group with this seed.
        weight_scale: the fresh network's weights are multiplied by it (large weights: a_φ
            then jumps between its floor and a_max across the state space).
    """

    label: str
    overrides: tuple[str, ...]
    checkpoint: str | None
    fresh_seed: int | None = None
    weight_scale: float = 1.0


#: The report's rows: the paper's law with its model, the Otter safeguard with the default
#: model and with the best safe tanh, the issue-17 safeguard with its model, and the Otter
#: safeguard with fresh networks (one with large weights).
DEFAULT_VARIANTS = (
    OtterVariant("paper law, paper model", ("safeguard=paper",), "pretrained/paper_otter.ckpt"),
    OtterVariant("Otter safeguard, default model", (), "pretrained/otter.ckpt"),
    OtterVariant("Otter safeguard, best safe tanh", (), None),
    OtterVariant(
        "issue-17 Otter safeguard, its model",
        ("safeguard=otter_speed",),
        "pretrained/otter_speed.ckpt",
    ),
    OtterVariant("Otter safeguard, fresh network seed=0", (), None, fresh_seed=0),
    OtterVariant("Otter safeguard, fresh network seed=1", (), None, fresh_seed=1),
    OtterVariant("Otter safeguard, fresh network seed=2", (), None, fresh_seed=2),
    OtterVariant(
        "Otter safeguard, fresh network seed=3, weights x10", (), None, 3, weight_scale=10.0
    ),
)


def variant_saturation(v: OtterVariant, cfg: RunConfig) -> Saturation | None:
    """σ of a variant: its checkpoint, or a fresh network of ``cfg``'s saturation group with
    seed ``v.fresh_seed`` and weights × ``v.weight_scale``; None for the best safe tanh."""
    if v.checkpoint is not None:
        return load_saturation(v.checkpoint)
    if v.fresh_seed is None:
        return None
    sat = build_saturation(replace_path(cfg, "saturation.seed", int(v.fresh_seed)))
    sat = sat.to(torch.float64)
    with torch.no_grad():
        for p in sat.parameters():
            p.mul_(v.weight_scale)
    return sat


def avoidability_section(
    cfg: RunConfig, sc: ScenarioSet, step_s: float = 0.1
) -> tuple[dict[str, Any], Avoidability]:
    """The oracle's verdict on ``sc`` over the report's horizon, with the unavoidable listed."""
    parts = otter_parts(cfg)
    verdict = avoidability(
        parts.otter,
        parts.autopilot,
        sc,
        float(cfg.sim.horizon_s),
        step_s,
        actuators=parts.actuators,
    )
    listed = [
        {"index": i, "label": sc.labels[i], "best_clearance_m": float(verdict.clearance_m[i])}
        for i in verdict.unavoidable_indices
    ]
    section = {
        "encounters": len(sc),
        "avoidable": int(verdict.avoidable.sum()),
        "unavoidable": len(listed),
        "unavoidable_encounters": listed,
        "horizon_s": float(cfg.sim.horizon_s),
        "witnesses": _witness_counts(verdict.witness),
    }
    return section, verdict


def _witness_counts(witness: Sequence[str]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for w in witness:
        key = w or "none"
        counts[key] = counts.get(key, 0) + 1
    return dict(sorted(counts.items()))


def variant_row(
    label: str, r: ClearanceResult, avoidable: NDArray[np.bool_], a_m: float | None
) -> dict[str, Any]:
    """One table row of ``r`` (see the module docstring); ``avoidable`` (S,) bool."""
    c = r.min_clearance_m
    bad = entered(c)
    assert r.loss is not None and r.course_error_rad is not None
    return {
        "variant": label,
        "a_m": a_m,
        "entries_avoidable": int(np.sum(bad & avoidable)),
        "entries_unavoidable": int(np.sum(bad & ~avoidable)),
        "entering_avoidable": [int(i) for i in np.flatnonzero(bad & avoidable)][:25],
        "min_clearance_avoidable_m": float(c[avoidable].min()) if avoidable.any() else None,
        "min_clearance_m": float(c.min()),
        "loss_avoidable": float(r.loss[avoidable].sum()),
        "max_course_error_near_boundary_deg": math.degrees(float(r.course_error_rad.max())),
        "histogram": histogram(c),
        "wall_s": r.wall_s,
    }


def best_safe_tanh(
    cfg: RunConfig,
    sc: ScenarioSet,
    avoidable: NDArray[np.bool_],
    chunk: int,
    bracket: tuple[float, float] = (1.0, 8.0),
    a_tol_m: float = 0.02,
    count: int = 4,
    a_search_max_m: float = 64.0,
) -> tuple[float, ClearanceResult, dict[str, Any]]:
    """The best safe tanh(B/a) on the avoidable encounters of ``sc`` (module docstring, 3).

    Returns ``(a, result at a, {"a_min_m", "bisection", "grid"})``. When no a up to
    ``a_search_max_m`` is safe (e.g. propellers with ``surge_first``, which leave no yaw moment
    at full thrust), ``a_min_m`` is None, the grid is empty and the row is the a tried with the
    largest clearance, so that the report still shows how far from safe tanh gets.
    """
    sub = sc.subset(np.flatnonzero(avoidable).tolist())
    cache: dict[float, ClearanceResult] = {}

    def run(a: float) -> ClearanceResult:
        if a not in cache:
            cache[a] = simulate_clearance(cfg, sub, tanh_saturation(cfg, a), chunk)
            log.info("tanh a=%.4g m: %d entries", a, cache[a].entries)
        return cache[a]

    def clearance(a: float) -> float:
        c = run(a).min_clearance_m
        return math.nan if bool(np.isnan(c).any()) else float(c.min())

    if a_min_time(cfg) > 0 and clearance(FLOOR_LAW_A_M) >= 0:  # the floor law is safe
        a_min = FLOOR_LAW_A_M
        history = [{"a": a_min, "min_clearance_m": clearance(a_min)}]
    else:
        lo_hi = (FLOOR_LAW_A_M, bracket[1]) if a_min_time(cfg) > 0 else bracket
        if not clearance(a_search_max_m) >= 0:  # nothing safe (NaN counts as unsafe)
            tried = {a: clearance(a) for a in cache}
            a = max(tried, key=lambda k: -math.inf if math.isnan(tried[k]) else tried[k])
            log.warning("no safe tanh up to a = %g m; the row shows a = %g m", max(tried), a)
            history = [{"a": k, "min_clearance_m": v} for k, v in tried.items()]
            return (
                a,
                simulate_clearance(cfg, sc, tanh_saturation(cfg, a), chunk),
                {
                    "a_min_m": None,
                    "no_safe_a_up_to_m": max(tried),
                    "bisection": history,
                    "grid": [],
                },
            )
        a_min, history = find_a_min(clearance, *lo_hi, clearance_tol_m=0.05, a_tol_m=a_tol_m)
    grid = []
    for a in tanh_values(cfg, sub, a_min, count, 0.25):
        r = run(a)
        assert r.loss is not None
        grid.append({"a_m": a, "entries": r.entries, "loss_avoidable": float(r.loss.sum())})
    safe = [g for g in grid if g["entries"] == 0]
    best = min(safe, key=lambda g: g["loss_avoidable"])["a_m"]
    full = simulate_clearance(cfg, sc, tanh_saturation(cfg, best), chunk)
    return best, full, {"a_min_m": a_min, "bisection": history, "grid": grid}


#: The margin search lists the entering encounters' labels when there are at most this many.
MAX_LISTED = 25


class MarginSettings(Protocol):
    """What :func:`margin_section` reads of the report settings."""

    @property
    def otter_chunk(self) -> int: ...
    @property
    def margin_grid_m(self) -> tuple[float, ...]: ...
    @property
    def margin_tol_m(self) -> float: ...
    @property
    def candidate_m(self) -> float: ...


def _margin_evaluator(
    s: MarginSettings,
    cfg: RunConfig,
    sub: ScenarioSet,
    sat: Saturation,
    clearance_at_zero: np.ndarray,
    entering: dict[float, list[str]],
) -> Callable[[float], tuple[int, float]]:
    """margin [m] → (entries, min clearance [m]) on ``sub``; fills ``entering`` with labels."""

    def evaluate(m: float) -> tuple[int, float]:
        if m == 0.0:
            c = clearance_at_zero
        else:
            margin_cfg = with_overrides(cfg, guidance__safety_margin_m=m)
            c = simulate_clearance(margin_cfg, sub, sat, s.otter_chunk).min_clearance_m
        bad = np.flatnonzero(entered(c))
        if bad.size <= MAX_LISTED:
            entering[m] = [sub.labels[int(k)] for k in bad]
        return count_entries(c), float(c.min())

    return evaluate


def margin_section(
    s: MarginSettings, cfg: RunConfig, sc: ScenarioSet, sat: Saturation, base: ClearanceResult
) -> dict[str, Any]:
    """Smallest guidance margin with zero Otter entries on ``sc`` (module docstring, step 3)."""
    if base.entries == 0:
        return {
            "margin_m": 0.0,
            "largest_unsafe_m": None,
            "min_clearance_m": float(base.min_clearance_m.min()),
            "verified_on_full_set": True,
            "candidate_threshold_m": s.candidate_m,
            "rounds": [],
        }
    cand = set(np.flatnonzero(base.min_clearance_m < s.candidate_m).tolist())
    cand |= set(np.flatnonzero(entered(base.min_clearance_m)).tolist())
    rounds: list[dict[str, Any]] = []
    for _ in range(3):
        idx = sorted(cand)
        sub = sc.subset(idx)
        eager = with_overrides(cfg, sim__compile=False)

        entering: dict[float, list[str]] = {}
        evaluate = _margin_evaluator(s, eager, sub, sat, base.min_clearance_m[idx], entering)
        search = find_margin(evaluate, s.margin_grid_m, s.margin_tol_m)
        for h in search.history:
            h["entering"] = entering.get(h["margin_m"])  # type: ignore[assignment]
        entry: dict[str, Any] = {"candidates": len(idx), **asdict(search)}
        rounds.append(entry)
        if search.margin_m is None:
            break
        full = simulate_clearance(
            with_overrides(cfg, guidance__safety_margin_m=search.margin_m), sc, sat, s.otter_chunk
        )
        entry["verification"] = summary_stats(full)
        new = set(np.flatnonzero(entered(full.min_clearance_m)).tolist()) - cand
        if full.entries == 0 or not new:
            break
        cand |= new
    last = rounds[-1]
    verified = last.get("verification", {}).get("entries") == 0
    return {
        "margin_m": last["margin_m"] if verified else None,
        "largest_unsafe_m": last["lower_m"],
        "min_clearance_m": last["verification"]["min_clearance_m"] if verified else None,
        "verified_on_full_set": verified,
        "candidate_threshold_m": s.candidate_m,
        "rounds": rounds,
    }
