"""Per-scenario metrics of ``evaluate.py``, computed from the ``trajectories.npz`` arrays.

Every function takes the *scenario-first* numpy arrays that :mod:`safeguard_nn.evaluation.evaluator`
stores in ``trajectories.npz`` (shapes (S, N, ...), float64), so that anyone can recompute
``metrics.json`` from that file alone. All computations are vectorised over the S scenarios.

Definitions (t_k, k = 0 … N−1, evenly spaced by Δt = (t_{N−1} − t_0)/(N − 1)):

- ``min_clearance_m``: min over k and obstacles of |p_k − p_o(t_k)| − r with the *true* radius
  r (no guidance margin) and the obstacle's centre at t_k, p_o(t_k) = ``obstacles`` +
  t_k·``obstacle_velocity`` (moving obstacles); negative = inside an obstacle. ``entered``: below
  −``ENTRY_TOLERANCE_M`` (1 µm, :func:`safeguard_nn.geometry.obstacles.entered`).
- ``max_barrier_m``: max over k of B (the barrier of the most critical obstacle with the
  guidance radius r + margin); > 0 means the guidance's safe set was left.
- ``max_abs_cross_track_m``: max over k of |ε₂|.
- ``evasive_time_s``: (number of samples outside 𝒩) × Δt — every sample stands for one sample
  spacing of time; samples k = 0 … N−1 all count.
- ``return_time_s``: t_k of the first sample k *after* the last sample outside 𝒩 with
  |ε₂| < 0.5 m (time since the start of the run, s). ``None`` if the vehicle never left 𝒩
  (nothing to return from) or never came back within the horizon (including the case that the
  last sample is outside 𝒩).
- ``return_after_cpa_s``: from the trajectory alone (so that two safeguards compare): t_k of
  the first sample after the closest approach (the sample of ``min_clearance_m``) from which
  |ε₂| stays below 0.5 m to the end of the horizon; ``None`` if it never does.
- ``extra_path_length_m``: ``path_length_m`` minus the path length covered, θ_{N−1} − θ_0.
- ``max_abs_turn_rate_deg_s``: max over k of |ω| in °/s (Otter: yaw rate r; unicycle: the
  course rate by central differences).
- ``path_length_m``: Σ_k |p_{k+1} − p_k|, the length of the sampled polyline.
- ``infeasible_time_s`` (moving obstacles only): (samples where no course met κ's threshold)
  × Δt — where the existence condition of docs/moving_obstacles.md failed and the law took
  the best effort (docs/moving_obstacles.md); ``no_solution``: whether that happened at all.
- ``colreg`` (moving obstacles only): per distinct obstacle ``{obstacle, situation, rule,
  complied}``: the COLREG situation at t = 0 from the start, the scenario's initial heading
  (``start_heading``) and the speed setpoint (:func:`safeguard_nn.guidance.colreg.classify`,
  the classification ``safeguard.side=colreg`` steers by), the rule applied and whether the
  trajectory complied (:func:`~safeguard_nn.guidance.colreg.compliance`; null where no rule
  applies).
- ``targets`` (issue 31): per distinct obstacle ``{target, cpa_m, tcpa_s, passing_m,
  near_miss}``: the closest point of approach (centre distance and its time), the passing
  clearance to the disc and whether it is a near miss (< 2 m, one Otter hull length);
  ``course_changes``: ``{count, apparent_count, changes}``, each change a maximal run turning one
  way faster than 1 °/s with its size and whether it is readily apparent (≥ 20°, COLREG Rule
  8(b)); :mod:`safeguard_nn.scoring.encounter_metrics` states where the thresholds come from.
  The summary counts ``near_miss_count``, ``course_change_count``,
  ``apparent_course_change_count``.
- ``loss``: the loss (25)–(27) per scenario (``total``, ``cross_track``, ``turn_rate``,
  ``entry``) by :func:`safeguard_nn.scoring.loss.closed_loop_loss` (samples k ≥ 1, as in eq. 25).
- ``objective``: the whole-encounter objective per scenario (``total``, ``cross_track``,
  ``turn_rate``, ``cpa``, ``apparent``, ``entry``) by
  :func:`safeguard_nn.scoring.encounter.encounter_objective`, with the config's weights
  (``loss.kind=encounter``) or else :class:`~safeguard_nn.scoring.encounter.EncounterWeights`'
  defaults with the config's ``c_entry``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from safeguard_nn.geometry.obstacles import clearance, entered
from safeguard_nn.guidance.colreg import RULES, SITUATIONS, classify, compliance
from safeguard_nn.scoring.encounter import EncounterWeights
from safeguard_nn.scoring.encounter_metrics import (
    RETURN_THRESHOLD_M,
    clearance_series,
    course_changes,
    distinct_obstacles,
    objective_parts,
    return_after_cpa_s,
    target_passes,
)
from safeguard_nn.scoring.loss import LossWeights, closed_loop_loss
from safeguard_nn.vehicles.trajectory import Trajectory

__all__ = [
    "NUMERIC_METRICS",
    "OBJECTIVE_PARTS",
    "RETURN_THRESHOLD_M",
    "clearance_series",
    "evasive_time_s",
    "loss_parts",
    "min_clearance_m",
    "objective_parts",
    "path_length_m",
    "return_after_cpa_s",
    "return_time_s",
    "sample_spacing_s",
    "scenario_metrics",
    "summarize",
]

#: Per-scenario numeric metrics aggregated by :func:`summarize` (besides the loss parts).
NUMERIC_METRICS = (
    "min_clearance_m",
    "max_barrier_m",
    "max_abs_cross_track_m",
    "evasive_time_s",
    "return_time_s",
    "max_abs_turn_rate_deg_s",
    "path_length_m",
    "return_after_cpa_s",
    "extra_path_length_m",
)
LOSS_PARTS = ("total", "cross_track", "turn_rate", "entry")
OBJECTIVE_PARTS = ("total", "cross_track", "turn_rate", "cpa", "apparent", "entry")

Array = NDArray[Any]


def sample_spacing_s(t: Array) -> float:
    """Δt = (t_{N−1} − t_0)/(N − 1) [s] of the output grid (0 for a single sample)."""
    return float((t[-1] - t[0]) / (t.shape[0] - 1)) if t.shape[0] > 1 else 0.0


def min_clearance_m(
    p: Array, obstacles: Array, velocity: Array | None = None, t: Array | None = None
) -> Array:
    """min over time and obstacles of |p − p_o(t)| − r [m], (S,); p (S, N, 2), obstacles
    (S, K, 3) at t = 0, velocity (S, K, 2) [m/s] (None: static) at the output times t (N,)."""
    pt = torch.from_numpy(np.ascontiguousarray(p.transpose(1, 0, 2)))
    obs = torch.from_numpy(obstacles).to(pt.dtype)
    if velocity is None or not np.any(velocity):
        return clearance(pt, obs).min(dim=0).values.numpy()
    if t is None:
        raise ValueError("the clearance to moving obstacles needs the output times t")
    w = torch.from_numpy(np.asarray(velocity)).to(pt.dtype)
    c = clearance(pt, obs, w, torch.from_numpy(np.asarray(t)).to(pt.dtype))
    return c.min(dim=0).values.numpy()


def evasive_time_s(t: Array, nominal: Array) -> Array:
    """Time outside 𝒩: (samples outside 𝒩) × Δt [s], (S,); nominal (S, N) bool."""
    return (~nominal).sum(axis=1) * sample_spacing_s(t)


def return_time_s(
    t: Array, nominal: Array, eps: Array, threshold: float = RETURN_THRESHOLD_M
) -> Array:
    """First t_k after the last sample outside 𝒩 with |ε₂| < ``threshold`` [s], NaN if none.

    Args:
        t: output times (N,) [s].
        nominal: membership of 𝒩, (S, N) bool.
        eps: (along-track, cross-track) errors (S, N, 2) [m].
        threshold: return threshold [m].

    Returns:
        (S,) times [s]; NaN where the vehicle never left 𝒩 or never returned.
    """
    evasive = ~nominal
    n = nominal.shape[1]
    ever = evasive.any(axis=1)
    last = n - 1 - np.argmax(evasive[:, ::-1], axis=1)
    after = np.arange(n)[None, :] > last[:, None]
    back = after & (np.abs(eps[..., 1]) < threshold)
    first = np.argmax(back, axis=1)
    ok = ever & back.any(axis=1)
    return np.where(ok, t[first], np.nan)


def path_length_m(p: Array) -> Array:
    """Length of the sampled polyline Σ_k |p_{k+1} − p_k| [m], (S,)."""
    return np.linalg.norm(np.diff(p, axis=1), axis=-1).sum(axis=1)


def loss_parts(arrays: Mapping[str, Array], weights: LossWeights) -> dict[str, Array]:
    """The loss (25)–(27) per scenario from the arrays, by :func:`closed_loop_loss`.

    Only ``p``, ``nominal``, ``eps``, ``turn_rate``, ``obstacles`` and ``t`` enter the loss; the
    other fields of the :class:`Trajectory` handed to it are placeholders.
    """

    def tf(name: str) -> torch.Tensor:  # scenario-first numpy → time-first torch
        a = np.asarray(arrays[name])
        return torch.from_numpy(np.ascontiguousarray(np.swapaxes(a, 0, 1)))

    p, nominal, eps, omega = tf("p"), tf("nominal"), tf("eps"), tf("turn_rate")
    zeros = torch.zeros_like(omega)
    traj = Trajectory(
        t=torch.from_numpy(np.asarray(arrays["t"])),
        x=p,
        p=p,
        theta=zeros,
        course_cmd=p,
        nominal_course=p,
        B=zeros,
        sigma=zeros,
        nominal=nominal,
        eps=eps,
        course=zeros,
        heading=zeros,
        turn_rate=omega,
        speed=zeros,
    )
    w = arrays.get("obstacle_velocity")
    lb = closed_loop_loss(
        traj,
        weights,
        torch.from_numpy(np.asarray(arrays["obstacles"])),
        None if w is None or not np.any(w) else torch.from_numpy(np.asarray(w)),
    )
    return {
        "total": lb.per_scenario.numpy(),
        "cross_track": lb.cross_track.numpy(),
        "turn_rate": lb.turn_rate.numpy(),
        "entry": lb.entry.numpy(),
    }


def colreg_rows(arrays: Mapping[str, Array]) -> list[list[dict[str, Any]]] | None:
    """Per scenario, per distinct obstacle: COLREG situation, rule and compliance (module
    docstring); None for a set without moving obstacles."""
    w = arrays.get("obstacle_velocity")
    if w is None or not np.any(w):
        return None

    def f64(name: str) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(np.asarray(arrays[name], dtype=np.float64)))

    obs, vel = f64("obstacles"), torch.from_numpy(np.asarray(w, dtype=np.float64))
    # the scenario's heading (what safeguard.side=colreg classifies with), not the first
    # sample's: the unicycle's course at t = 0 is already the safeguarded one
    heading0 = f64("start_heading") if "start_heading" in arrays else f64("heading")[:, 0]
    situation = classify(f64("start"), heading0, f64("speed_setpoint"), obs, vel)
    p = f64("p").transpose(0, 1).contiguous()
    course = f64("course").transpose(0, 1).contiguous()
    complied = compliance(f64("t"), p, course, obs, vel, situation)
    out = []
    for s, distinct in enumerate(distinct_obstacles(obs.numpy(), vel.numpy())):
        rows = []
        for k in distinct:
            code, c = int(situation[s, k]), float(complied[s, k])
            rows.append(
                {
                    "obstacle": k,
                    "situation": SITUATIONS[code],
                    "rule": RULES[code],
                    "complied": None if math.isnan(c) else bool(c > 0.5),
                }
            )
        out.append(rows)
    return out


def _value(x: float) -> float | None:
    """JSON-safe float: NaN/inf (diverged runs, undefined return times) become ``None``."""
    return float(x) if math.isfinite(float(x)) else None


def scenario_metrics(arrays: Mapping[str, Array], weights: LossWeights) -> list[dict[str, Any]]:
    """One dict of named metrics per scenario (see the module docstring), JSON-ready.

    Args:
        arrays: the ``trajectories.npz`` arrays (at least t, p, obstacles, nominal, eps, B,
            turn_rate, labels).
        weights: the loss weights of (25)–(27).
    """
    t, p, nominal, eps = arrays["t"], arrays["p"], arrays["nominal"].astype(bool), arrays["eps"]
    clear = min_clearance_m(p, arrays["obstacles"], arrays.get("obstacle_velocity"), t)
    columns = {
        "min_clearance_m": clear,
        "max_barrier_m": arrays["B"].max(axis=1),
        "max_abs_cross_track_m": np.abs(eps[..., 1]).max(axis=1),
        "evasive_time_s": evasive_time_s(t, nominal),
        "return_time_s": return_time_s(t, nominal, eps),
        "max_abs_turn_rate_deg_s": np.degrees(np.abs(arrays["turn_rate"]).max(axis=1)),
        "path_length_m": path_length_m(p),
        "return_after_cpa_s": return_after_cpa_s(
            t, eps, clearance_series(p, arrays["obstacles"], arrays.get("obstacle_velocity"), t)
        ),
        "extra_path_length_m": path_length_m(p) - (arrays["theta"][:, -1] - arrays["theta"][:, 0]),
    }
    loss = loss_parts(arrays, weights)
    objective = None
    if "path_course" in arrays:
        ew = weights.objective or EncounterWeights(c_entry=weights.c_entry)
        objective = objective_parts(arrays, ew)
    rules = colreg_rows(arrays)
    passes = target_passes(t, p, arrays["obstacles"], arrays.get("obstacle_velocity"))
    turns = course_changes(t, arrays["course"]) if "course" in arrays else None
    rows = []
    for s, label in enumerate(arrays["labels"].tolist()):
        row: dict[str, Any] = {
            "index": s,
            "label": str(label),
            "entered": bool(entered(clear[s : s + 1])[0]),
        }
        row.update({k: _value(v[s]) for k, v in columns.items()})
        if "infeasible" in arrays:
            bad = np.asarray(arrays["infeasible"][s], dtype=bool)
            row["no_solution"] = bool(bad.any())
            row["infeasible_time_s"] = float(bad.sum() * sample_spacing_s(t))
        if rules is not None:
            row["colreg"] = rules[s]
        row["targets"] = passes[s]
        if turns is not None:
            row["course_changes"] = turns[s]
        row["loss"] = {k: _value(loss[k][s]) for k in LOSS_PARTS}
        if objective is not None:
            row["objective"] = {k: _value(objective[k][s]) for k in OBJECTIVE_PARTS}
        rows.append(row)
    return rows


def _stats(values: Sequence[float | None]) -> dict[str, float | int | None]:
    """min, max, mean over the defined values, and how many were defined (``count``)."""
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if v.size == 0:
        return {"count": 0, "min": None, "max": None, "mean": None}
    return {
        "count": int(v.size),
        "min": float(v.min()),
        "max": float(v.max()),
        "mean": float(v.mean()),
    }


def _complied(rows: Sequence[Mapping[str, Any]], value: bool) -> int:
    """Obstacle encounters (over all scenarios) whose COLREG compliance is ``value``."""
    return sum(c["complied"] is value for r in rows for c in r.get("colreg", ()))


def summarize(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Aggregate :func:`scenario_metrics` rows.

    Returns:
        ``scenarios`` (S), ``entered_count``, ``evasive_count`` (scenarios that left 𝒩),
        ``returned_count`` (scenarios with a return time), ``loss_sum`` (each loss part summed
        over the scenarios; ``loss_sum.total`` is 𝓛 of eq. 28), ``objective_sum`` (the same for the
        whole-encounter objective, where the rows have it), and for every numeric metric
        and ``loss_<part>`` a dict ``{count, min, max, mean}`` over the scenarios where it is
        defined (``count``: how many).
    """
    out: dict[str, Any] = {
        "scenarios": len(rows),
        "entered_count": sum(bool(r["entered"]) for r in rows),
        "evasive_count": sum((r["evasive_time_s"] or 0.0) > 0 for r in rows),
        "returned_count": sum(r["return_time_s"] is not None for r in rows),
        "no_solution_count": sum(bool(r.get("no_solution", False)) for r in rows),
        "colreg_complied": _complied(rows, True),
        "colreg_not_complied": _complied(rows, False),
        "near_miss_count": sum(c["near_miss"] for r in rows for c in r.get("targets", ())),
        "course_change_count": sum(
            r["course_changes"]["count"] for r in rows if "course_changes" in r
        ),
        "apparent_course_change_count": sum(
            r["course_changes"]["apparent_count"] for r in rows if "course_changes" in r
        ),
        "loss_sum": {
            k: (
                None
                if any(r["loss"][k] is None for r in rows)
                else float(sum(r["loss"][k] for r in rows))
            )
            for k in LOSS_PARTS
        },
    }
    if rows and all("objective" in r for r in rows):
        out["objective_sum"] = {
            k: (
                None
                if any(r["objective"][k] is None for r in rows)
                else float(sum(r["objective"][k] for r in rows))
            )
            for k in OBJECTIVE_PARTS
        }
    for name in NUMERIC_METRICS:
        out[name] = _stats([r[name] for r in rows])
    for k in LOSS_PARTS:
        out[f"loss_{k}"] = _stats([r["loss"][k] for r in rows])
    return out
