"""The trajectory-only metrics of issue 30, from the ``trajectories.npz`` arrays.

Beside :mod:`safeguard_nn.scoring.metrics` (which aggregates them): the clearance at every
sample, the return time after the closest approach, and the whole-encounter objective
(:mod:`safeguard_nn.scoring.encounter`) per scenario. None of them reads the nominal set 𝒩,
so two safeguards compare by them. Arrays are scenario-first (S, N, ...), float64.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from safeguard_nn.geometry.obstacles import clearance
from safeguard_nn.scoring.encounter import EncounterWeights, encounter_objective

__all__ = ["RETURN_THRESHOLD_M", "clearance_series", "objective_parts", "return_after_cpa_s"]

Array = NDArray[Any]

#: |ε₂| below which the vehicle counts as back on its path [m].
RETURN_THRESHOLD_M = 0.5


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
