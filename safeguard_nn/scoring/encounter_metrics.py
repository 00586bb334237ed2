"""The trajectory-only metrics of issues 30 and 31, from the ``trajectories.npz`` arrays.

Beside :mod:`safeguard_nn.scoring.metrics` (which aggregates them): the clearance at every
sample, the return time after the closest approach, the whole-encounter objective
(:mod:`safeguard_nn.scoring.encounter`) per scenario, and what collision-avoidance studies
score by (issue 31): each target's closest point of approach and whether it was a near miss
(:func:`target_passes`), and the course changes and whether each was readily apparent
(:func:`course_changes`). None of them reads the nominal set 𝒩, so two safeguards compare by
them. Arrays are scenario-first (S, N, ...), float64.

Thresholds, scaled to the Otter (L = 2.0 m, 1–3.5 m/s): a **near miss** is a pass closer than
:data:`NEAR_MISS_M` = 2 m to a target's disc (one hull length; the objective's ``d_cpa_m``);
a **course change** is a maximal run of samples turning one way faster than
:data:`STEADY_RATE_DEG_S` = 1 °/s (the Otter's autopilot holds a course to well below it), its
size the course turned over the run; it is **apparent** from :data:`APPARENT_DEG` = 20° (COLREG
Rule 8(b) asks a change "large enough to be readily apparent"; 20–30° is the usual reading, and
the objective's ``apparent_deg``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from safeguard_nn.geometry.obstacles import clearance
from safeguard_nn.scoring.encounter import EncounterWeights, encounter_objective

__all__ = [
    "APPARENT_DEG",
    "NEAR_MISS_M",
    "RETURN_THRESHOLD_M",
    "STEADY_RATE_DEG_S",
    "clearance_series",
    "course_changes",
    "distinct_obstacles",
    "objective_parts",
    "return_after_cpa_s",
    "target_passes",
]

Array = NDArray[Any]

#: |ε₂| below which the vehicle counts as back on its path [m].
RETURN_THRESHOLD_M = 0.5
#: Passing clearance to a target's disc below which the pass is a near miss [m].
NEAR_MISS_M = 2.0
#: Course rate above which the vessel counts as changing course [°/s].
STEADY_RATE_DEG_S = 1.0
#: Smallest readily apparent course change [°].
APPARENT_DEG = 20.0


def return_after_cpa_s(
    t: Array, eps: Array, clearance_tk: Array, threshold: float = RETURN_THRESHOLD_M
) -> Array:
    """First t_k after the closest approach from which |ε₂| < ``threshold`` to the end [s], (S,).

    Args:
        t: output times (N,) [s].
        eps: (along-track, cross-track) errors (S, N, 2) [m].
        clearance_tk: clearance at every sample (S, N) [m]; its first minimum is the CPA.
        threshold: return threshold [m].

    Returns:
        NaN where |ε₂| is not below the threshold at the last sample.
    """
    n = t.shape[0]
    cpa = np.argmin(clearance_tk, axis=1)
    far = np.abs(eps[..., 1]) >= threshold
    after = np.arange(n)[None, :] >= cpa[:, None]
    bad = far & after
    last_bad = np.where(bad.any(axis=1), n - 1 - np.argmax(bad[:, ::-1], axis=1), cpa - 1)
    k = last_bad + 1
    ok = k < n
    return np.where(ok, t[np.minimum(k, n - 1)], np.nan)


def clearance_series(p: Array, obstacles: Array, velocity: Array | None, t: Array) -> Array:
    """|p − p_o(t_k)| − r at every sample, min over the obstacles [m], (S, N)."""
    pt = torch.from_numpy(np.ascontiguousarray(p.transpose(1, 0, 2)))
    obs = torch.from_numpy(obstacles).to(pt.dtype)
    w = None if velocity is None or not np.any(velocity) else torch.from_numpy(velocity)
    tt = torch.from_numpy(np.asarray(t)).to(pt.dtype)
    return clearance(pt, obs, None if w is None else w.to(pt.dtype), tt).numpy().T


def objective_parts(arrays: Mapping[str, Array], weights: EncounterWeights) -> dict[str, Array]:
    """The whole-encounter objective per scenario from the arrays (``objective`` above)."""

    def tf(name: str) -> torch.Tensor:  # scenario-first numpy → time-first torch
        a = np.asarray(arrays[name], dtype=np.float64)
        return torch.from_numpy(np.ascontiguousarray(np.swapaxes(a, 0, 1)))

    w = arrays.get("obstacle_velocity")
    e = encounter_objective(
        torch.from_numpy(np.asarray(arrays["t"], dtype=np.float64)),
        tf("p"),
        tf("eps")[..., 1],
        tf("turn_rate"),
        tf("course"),
        tf("path_course"),
        torch.from_numpy(np.asarray(arrays["obstacles"], dtype=np.float64)),
        weights,
        None if w is None or not np.any(w) else torch.from_numpy(np.asarray(w)),
    )
    parts = {
        "total": e.per_scenario,
        "cross_track": e.cross_track,
        "turn_rate": e.turn_rate,
        "cpa": e.cpa,
        "apparent": e.apparent,
        "entry": e.entry,
    }
    return {k: v.numpy() for k, v in parts.items()}


def distinct_obstacles(obstacles: Array, velocity: Array) -> list[list[int]]:
    """Per scenario, the indices of its distinct obstacles (S, K, 3) with velocities (S, K, 2):
    the padding repeats an encounter's last obstacle, and a repeat is one target."""
    out = []
    for s in range(obstacles.shape[0]):
        keep: list[int] = []
        seen: list[tuple[float, ...]] = []
        for k in range(obstacles.shape[1]):
            key = (*obstacles[s, k].tolist(), *velocity[s, k].tolist())
            if key not in seen:
                seen.append(key)
                keep.append(k)
        out.append(keep)
    return out


def target_passes(
    t: Array, p: Array, obstacles: Array, velocity: Array | None, near_miss_m: float = NEAR_MISS_M
) -> list[list[dict[str, Any]]]:
    """Per scenario, per distinct target (the padding's copies once): the closest point of
    approach — centre distance ``cpa_m`` [m] at ``tcpa_s`` [s] over the samples —, the passing
    clearance to its disc ``passing_m`` = cpa − r [m] and ``near_miss`` (< ``near_miss_m``)."""
    w = np.zeros((*obstacles.shape[:-1], 2)) if velocity is None else velocity
    centre = obstacles[None, :, :, :2] + t[:, None, None, None] * w[None]  # (N, S, K, 2)
    dist = np.linalg.norm(p.transpose(1, 0, 2)[:, :, None, :] - centre, axis=-1)  # (N, S, K)
    k_min = np.argmin(dist, axis=0)  # (S, K)
    out = []
    for s, distinct in enumerate(distinct_obstacles(obstacles, w)):
        rows = []
        for k in distinct:
            cpa = float(dist[k_min[s, k], s, k])
            passing = cpa - float(obstacles[s, k, 2])
            rows.append(
                {
                    "target": k,
                    "cpa_m": cpa,
                    "tcpa_s": float(t[k_min[s, k]]),
                    "passing_m": passing,
                    "near_miss": bool(passing < near_miss_m),
                }
            )
        out.append(rows)
    return out


def course_changes(
    t: Array,
    course: Array,
    rate_deg_s: float = STEADY_RATE_DEG_S,
    apparent_deg: float = APPARENT_DEG,
) -> list[dict[str, Any]]:
    """Per scenario: the course changes (maximal runs of sample intervals turning one way
    faster than ``rate_deg_s``), each ``{start_s, end_s, change_deg, apparent}``, and their
    ``count`` and ``apparent_count``. ``course`` (S, N) [rad], unwrapped here."""
    chi = np.degrees(np.unwrap(course, axis=1))
    rate = np.diff(chi, axis=1) / np.diff(t)[None, :]  # (S, N − 1) per interval
    turning = np.where(rate >= rate_deg_s, 1, np.where(rate <= -rate_deg_s, -1, 0))
    out = []
    n = turning.shape[1]
    for s in range(course.shape[0]):
        cut = np.flatnonzero(np.diff(turning[s]) != 0) + 1  # where a run of one sign ends
        changes = []
        for k, end in zip(np.r_[0, cut], np.r_[cut, n], strict=True):
            if turning[s, k] == 0:
                continue
            change = float(chi[s, end] - chi[s, k])  # intervals k … end − 1: samples k … end
            changes.append(
                {
                    "start_s": float(t[k]),
                    "end_s": float(t[end]),
                    "change_deg": change,
                    "apparent": bool(abs(change) >= apparent_deg),
                }
            )
        out.append(
            {
                "count": len(changes),
                "apparent_count": sum(c["apparent"] for c in changes),
                "changes": changes,
            }
        )
    return out
