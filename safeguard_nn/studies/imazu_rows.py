"""The Imazu study's per-case figures of one variant (:func:`case_rows`) and the search for
the best safe tanh(B/a) (:func:`search_tanh`); docs/imazu.md defines each figure. Split from
:mod:`safeguard_nn.studies.imazu`, which runs the study."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from safeguard_nn.geometry.obstacles import entered
from safeguard_nn.guidance.colreg import RULES, SITUATIONS, compliance
from safeguard_nn.scoring.encounter_metrics import (
    NEAR_MISS_M,
    course_changes,
    return_after_cpa_s,
)

__all__ = ["case_rows", "lengths", "search_tanh", "totals"]
#: The situation that counts apart from the rules that ask the own ship to act.
STAND_ON = "CROSSING_STAND_ON"

log = logging.getLogger(__name__)

Arrays = dict[str, np.ndarray]


def lengths(p: np.ndarray) -> np.ndarray:
    """Cumulative polyline length (S, N) [m] of positions (S, N, 2), 0 at the first sample."""
    seg = np.linalg.norm(np.diff(p, axis=1), axis=-1)
    return np.concatenate((np.zeros_like(seg[:, :1]), np.cumsum(seg, axis=1)), axis=1)


def _interp(x: float, xs: np.ndarray, ys: np.ndarray) -> float:
    """ys at x by linear interpolation in increasing xs, extrapolated linearly past the end."""
    if x <= xs[-1]:
        return float(np.interp(x, xs, ys))
    slope = (ys[-1] - ys[-2]) / max(xs[-1] - xs[-2], 1e-300)
    return float(ys[-1] + (x - xs[-1]) * slope)


def _colreg(complied: np.ndarray, situation: np.ndarray) -> list[dict[str, Any]]:
    return [
        {"situation": SITUATIONS[int(c)], "rule": RULES[int(c)], "complied": float(ok)}
        for c, ok in zip(situation, complied, strict=True)
    ]


def case_rows(
    arr: Arrays, ref: Arrays, targets: Sequence[int], situation: np.ndarray
) -> list[dict[str, Any]]:
    """Per case s the figures of one variant (docs/imazu.md defines each); ``targets[s]`` is
    the number of real targets (the rows after it are padding), ``situation`` (S, K) codes."""
    t, p, obs, w = arr["t"], arr["p"], arr["obstacles"], arr["obstacle_velocity"]
    centre = obs[:, None, :, :2] + t[None, :, None, None] * w[:, None]  # (S, N, K, 2)
    dist = np.linalg.norm(p[:, :, None] - centre, axis=-1)  # (S, N, K)
    pt, ct = torch.from_numpy(p.swapaxes(0, 1)), torch.from_numpy(arr["course"].T)
    ts, ws = torch.from_numpy(t), torch.from_numpy(w)
    ok = compliance(ts, pt, ct, torch.from_numpy(obs), ws, torch.from_numpy(situation)).numpy()
    length, ref_length = lengths(p), lengths(ref["p"])
    along, ref_along = (a["theta"] + a["eps"][..., 0] for a in (arr, ref))  # θ + ε₁
    turns = course_changes(t, arr["course"])
    rows = []
    for s, k in enumerate(targets):
        d = dist[s, :, :k]
        gap = d - obs[s, :k, 2]  # (N, k): the clearance to each target at every sample
        clearance = float(gap.min())
        back = return_after_cpa_s(t, arr["eps"][s : s + 1], gap.min(axis=1)[None])[0]
        t_ref = _interp(float(along[s, -1]), np.maximum.accumulate(ref_along[s]), t)
        colreg = _colreg(ok[s, :k], situation[s, :k])
        applicable = [c["complied"] for c in colreg if not math.isnan(c["complied"])]
        rows.append(
            {
                "collision": bool(entered(np.array(clearance))),
                "min_clearance_m": clearance,
                "cpa_m": d.min(axis=0).tolist(),
                "cpa_time_s": t[d.argmin(axis=0)].tolist(),
                "path_m": float(length[s, -1]),
                "extra_path_m": float(length[s, -1] - _interp(t_ref, t, ref_length[s])),
                "extra_path_horizon_m": float(length[s, -1] - ref_length[s, -1]),
                "extra_time_s": float(t[-1] - t_ref),
                "max_cross_track_m": float(np.abs(arr["eps"][s, :, 1]).max()),
                "near_misses": int((gap.min(axis=0) < NEAR_MISS_M).sum()),
                "course_changes": turns[s]["count"],
                "apparent_course_changes": turns[s]["apparent_count"],
                "return_after_cpa_s": None if math.isnan(back) else float(back),
                "no_solution": bool(arr["infeasible"][s].any()) if "infeasible" in arr else False,
                "colreg": colreg,
                "colreg_complied": bool(all(c == 1.0 for c in applicable)) if applicable else None,
            }
        )
    return rows


def search_tanh(
    run: Callable[[float], tuple[int, float]], lo: float, hi: float, tol: float
) -> dict[str, Any]:
    """Smallest a in [lo, hi] with no collision, ``run(a) = (collisions, min clearance)``.

    ``hi`` first: if it collides, the doubling grid lo, 2lo, ... , hi is evaluated and the a
    with the fewest collisions (then the largest clearance) is taken (``collision_free``
    False). Otherwise lo, and if lo collides the bracket [lo, hi] is halved until it is
    narrower than ``tol``; the answer is its safe upper end (assumes "safe" monotone in a)."""
    seen: dict[float, tuple[int, float]] = {}

    def probe(a: float) -> int:
        if a not in seen:
            seen[a] = run(a)
            log.info("tanh a=%.4g m: %d collisions, min clearance %.3g m", a, *seen[a])
        return seen[a][0]

    def out(a: float, free: bool) -> dict[str, Any]:
        history = [{"a_m": k, "collisions": c, "min_clearance_m": m} for k, (c, m) in seen.items()]
        return {"a_m": a, "collision_free": free, "history": history}

    if probe(hi) > 0:
        grid = [lo * 2.0**k for k in range(64) if lo * 2.0**k < hi]
        for a in grid:
            probe(a)
        return out(min(seen, key=lambda a: (seen[a][0], -seen[a][1], a)), False)
    if probe(lo) == 0:
        return out(lo, True)
    while hi - lo >= tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if probe(mid) == 0 else (mid, hi)
    return out(hi, True)


def totals(
    rows: Sequence[dict[str, Any]], hypotheses: Sequence[bool], avoidable: Sequence[bool] | None
) -> dict[str, Any]:
    """Totals of one variant over the cases; ``hypotheses[s]``: both hold on case s;
    ``avoidable[s]``: the oracle found a manoeuvre avoiding every target of case s (None: no
    oracle was run)."""
    pairs = [c for r in rows for c in r["colreg"]]
    every = _share(pairs)
    hit = [r["collision"] for r in rows]
    back = [r["return_after_cpa_s"] for r in rows if r["return_after_cpa_s"] is not None]
    return {
        "cases": len(rows),
        "collisions": sum(hit),
        "collisions_avoidable": (
            None if avoidable is None else sum(a and b for a, b in zip(hit, avoidable, strict=True))
        ),
        "collisions_hypotheses_hold": sum(a and b for a, b in zip(hit, hypotheses, strict=True)),
        "min_cpa_m": min(min(r["cpa_m"]) for r in rows),
        "min_clearance_m": min(r["min_clearance_m"] for r in rows),
        "mean_extra_path_m": float(np.mean([r["extra_path_m"] for r in rows])),
        "mean_extra_time_s": float(np.mean([r["extra_time_s"] for r in rows])),
        "mean_max_cross_track_m": float(np.mean([r["max_cross_track_m"] for r in rows])),
        "colreg_applicable": every["applicable"],
        "colreg_complied": every["complied"],
        "colreg_rate": every["rate"],
        # the rules that ask the own ship to act (head-on, crossing give-way, overtaking), and
        # stand-on separately (Rule 17: keep course and speed until the give-way ship fails)
        "colreg_rule": _share([c for c in pairs if c["situation"] != STAND_ON]),
        "colreg_stand_on": _share([c for c in pairs if c["situation"] == STAND_ON]),
        "no_solution": sum(r["no_solution"] for r in rows),
        "near_misses": sum(r["near_misses"] for r in rows),
        "course_changes": sum(r["course_changes"] for r in rows),
        "apparent_course_changes": sum(r["apparent_course_changes"] for r in rows),
        "returned": len(back),
        "mean_return_after_cpa_s": float(np.mean(back)) if back else None,
    }


def _share(pairs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """How many of the target encounters with a rule complied: applicable, complied, rate."""
    comp = [c["complied"] for c in pairs if not math.isnan(c["complied"])]
    return {
        "applicable": len(comp),
        "complied": int(sum(comp)),
        "rate": float(np.mean(comp)) if comp else None,
    }
