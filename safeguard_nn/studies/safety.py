"""Safety checks on large random encounter sets: chunked simulation, clearance, margin search.

The building blocks of :mod:`safeguard_nn.studies.safety_report`
(``python -m safeguard_nn.studies.safety_report``, docs/safety.md):

- :func:`simulate_clearance` simulates a :class:`~safeguard_nn.scenarios.sets.ScenarioSet` in chunks
  through the library's normal path (:func:`~safeguard_nn.assembly.build.build_setup` +
  :func:`~safeguard_nn.sim.solve.run_setup`) and keeps, per scenario, only the minimum clearance
  over the output samples, its time and whether the vehicle passed all its obstacles.
- **Clearance** is min over samples and obstacles of |p − p_o| − r with the **true** radius r of
  ``scenarios.obstacles`` (:func:`safeguard_nn.geometry.obstacles.clearance`);
  ``guidance.safety_margin_m`` only inflates the radius inside the guidance law
  (:mod:`safeguard_nn.guidance.law`).
- An **entry** is a clearance below ``−ENTRY_TOLERANCE_M`` (1 µm): the fixed-step rk4 solution of
  a vehicle that slides along an obstacle's boundary (B → 0⁻, which Theorem 2 allows) leaves the
  disc by O(h⁴) (measured 4.3e-7 m at h = 0.02 s, 2.5e-8 m at 0.01 s, 1.4e-9 m at 0.005 s).
- :func:`find_margin` searches the smallest guidance margin with zero entries (grid, then
  bisection: :func:`safeguard_nn.studies.bisection.smallest_safe_on_grid`).
- :func:`with_overrides` varies a typed config by dotted keys (:func:`dataclasses.replace`,
  :mod:`safeguard_nn.config.replace`).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
import torch
from numpy.typing import NDArray

from safeguard_nn.assembly.build import build_loss_weights, build_setup
from safeguard_nn.common.device import HOST
from safeguard_nn.config.replace import replace_paths
from safeguard_nn.config.schema import RunConfig
from safeguard_nn.geometry.obstacles import entered
from safeguard_nn.geometry.plane import angle, ssa
from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.encounter_metrics import return_after_cpa_s
from safeguard_nn.scoring.loss import closed_loop_loss
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.studies.bisection import smallest_safe_on_grid

log = logging.getLogger(__name__)

__all__ = [
    "ClearanceResult",
    "MarginSearch",
    "count_entries",
    "find_margin",
    "histogram",
    "obstacle_progress",
    "scenario_parameters",
    "simulate_clearance",
    "summary_stats",
    "with_overrides",
]


FloatArray = NDArray[np.float64]
C = TypeVar("C", bound=RunConfig)


@dataclass
class ClearanceResult:
    """Per-scenario safety figures of one simulated set (arrays of shape (S,)).

    Attributes:
        min_clearance_m: min over the output samples and the obstacles of |p − p_o| − r [m]
            (true radius; negative = inside).
        time_s: time of that minimum [s].
        passed: the final path parameter θ lies beyond every obstacle (θ of the centre's
            projection plus its radius), i.e. the whole encounter was simulated.
        wall_s: wall time of the simulation [s].
        course_error_rad: max of the course-over-ground tracking error |ssa(χ − χ_d)| [rad] over the
            samples within ``near_m`` of an obstacle's true boundary (clearance below ``near_m``) at
            which the vessel closes on it (the clearance fell since the previous sample; since issue
            30: a vessel that opens the range after the CPA may lag a command that turned back to
            the path, which (A1) does not concern), which ``safeguard.tracking_error_deg`` bounds by
            assumption (docs/otter_safety.md, Proposition 1); 0 where no sample comes that near, and
            always 0 for the unicycle.
        loss: the total loss (25)–(28) of each scenario on the report's sample grid
            (``loss`` group of the config, true radii for the entry term).
        no_solution: (moving obstacles) whether, at some sample, no course met κ's threshold
            (the existence condition failed, docs/moving_obstacles.md); None for static sets.
        max_abs_cross_track_m: max over the samples of |ε₂| [m].
        return_after_cpa_s: ``scoring.encounter_metrics.return_after_cpa_s`` (NaN: not back on
            the path by the horizon).
    """

    min_clearance_m: FloatArray
    time_s: FloatArray
    passed: NDArray[np.bool_]
    wall_s: float = 0.0
    course_error_rad: FloatArray | None = None
    loss: FloatArray | None = None
    no_solution: NDArray[np.bool_] | None = None
    max_abs_cross_track_m: FloatArray | None = None
    return_after_cpa_s: FloatArray | None = None

    @property
    def entries(self) -> int:
        """Number of scenarios with clearance < −:data:`ENTRY_TOLERANCE_M`."""
        return count_entries(self.min_clearance_m)


def count_entries(min_clearance_m: FloatArray) -> int:
    """Number of entries (:func:`safeguard_nn.geometry.obstacles.entered`; NaN counts)."""
    return int(np.sum(entered(np.asarray(min_clearance_m, dtype=np.float64))))


def with_overrides(cfg: C, **keys: float | int | bool | str | None) -> C:
    """A copy of the typed ``cfg`` with dotted keys set, e.g. ``guidance.safety_margin_m``.

    Keyword names use ``__`` for the dot: ``with_overrides(cfg, guidance__safety_margin_m=1.0)``
    is ``replace(cfg, guidance=replace(cfg.guidance, safety_margin_m=1.0))``.
    """
    return replace_paths(cfg, {key.replace("__", "."): value for key, value in keys.items()})


def obstacle_progress(scenarios: ScenarioSet) -> torch.Tensor:
    """θ [m] beyond which a vehicle has passed every obstacle of its scenario, (S,).

    The path parameter of each obstacle centre's projection onto the path plus its radius, max
    over the obstacles (first pass of a closed path).
    """
    sc = scenarios.to(torch.float64)
    s, k = sc.obstacles.shape[:2]
    best = torch.full((s,), -math.inf, dtype=torch.float64)
    for j in range(k):
        theta = sc.path.project(sc.obstacles[:, j, :2])
        best = torch.maximum(best, theta + sc.obstacles[:, j, 2])
    return best


def simulate_clearance(
    cfg: RunConfig,
    scenarios: ScenarioSet,
    saturation: Saturation,
    chunk: int = 500,
    near_m: float = 1.0,
) -> ClearanceResult:
    """Simulate ``scenarios`` with ``saturation`` in chunks and keep the clearance figures.

    Args:
        cfg: a typed ``conf/evaluate.yaml`` (vehicle, guidance incl. the margin, sim).
        scenarios: the S scenarios.
        saturation: σ (used for every chunk).
        chunk: scenarios per simulated batch (bounds memory: the trajectory of a chunk holds
            ``sim.samples × chunk`` samples).
        near_m: clearance [m] below which a sample's course error counts in
            :attr:`ClearanceResult.course_error_rad`.
    """
    t0 = time.perf_counter()
    n = len(scenarios)
    clear = np.empty(n)
    when = np.empty(n)
    passed = np.empty(n, dtype=bool)
    course_error = np.zeros(n)
    loss = np.zeros(n)
    cross = np.zeros(n)
    back = np.zeros(n)
    no_solution: NDArray[np.bool_] | None = None
    weights = build_loss_weights(cfg)
    beyond = obstacle_progress(scenarios).numpy()
    for lo in range(0, n, max(1, int(chunk))):
        idx = list(range(lo, min(n, lo + int(chunk))))
        sub = scenarios.subset(idx)
        setup = build_setup(cfg, scenarios=sub, saturation=saturation)
        with torch.no_grad():
            traj = run_setup(setup).to(HOST)
        c = sub.clearance(traj.p.detach().to(torch.float64), traj.t.detach().to(torch.float64))
        err = ssa(traj.course.detach() - angle(traj.course_cmd.detach())).abs()
        # closing on the obstacle: the clearance fell since the previous sample (a boundary
        # point is reached only while closing, so that is where (A1) is needed)
        closing = torch.cat((torch.zeros_like(c[:1], dtype=torch.bool), c[1:] < c[:-1]))
        near = torch.where((c < near_m) & closing, err.to(torch.float64), 0.0)
        course_error[idx] = near.amax(dim=0).numpy()
        w = sub.velocity_if_moving
        per = closed_loop_loss(traj, weights, sub.obstacles.to(traj.p.dtype), w).per_scenario
        loss[idx] = per.detach().to(torch.float64).numpy()
        k = c.argmin(dim=0)
        clear[idx] = c.min(dim=0).values.numpy()
        when[idx] = traj.t.detach().to(torch.float64).numpy()[k.numpy()]
        passed[idx] = traj.theta[-1].detach().to(torch.float64).numpy() >= beyond[idx]
        eps = traj.eps.detach().to(torch.float64)
        cross[idx] = eps[..., 1].abs().amax(dim=0).numpy()
        t_np = traj.t.detach().to(torch.float64).numpy()
        back[idx] = return_after_cpa_s(t_np, eps.transpose(0, 1).numpy(), c.T.numpy())
        if "infeasible" in traj.diagnostics:
            if no_solution is None:
                no_solution = np.zeros(n, dtype=bool)
            no_solution[idx] = traj.diagnostics["infeasible"].any(dim=0).numpy()
        log.debug("chunk %d-%d: min clearance %.3g m", lo, idx[-1], float(clear[idx].min()))
    wall = time.perf_counter() - t0
    return ClearanceResult(clear, when, passed, wall, course_error, loss, no_solution, cross, back)


def histogram(
    c: FloatArray, hi_m: float | None = None, width_m: float = 0.25
) -> dict[str, list[float]]:
    """Histogram of clearances ``c`` [m] in bins of ``width_m`` from min(−1, ⌊min c⌋).

    Clearances in [−ENTRY_TOLERANCE_M, 0) are not entries (rk4 error of a vehicle sliding
    along a boundary) and count in the bin that starts at 0, so every bar below 0 is an entry.

    Args:
        c: clearances [m].
        hi_m: upper end [m] (values beyond it count in the last bin); default ⌈max c⌉ (≥ 1).
        width_m: bin width [m].
    """
    c = np.where((c < 0) & ~entered(c), 0.0, c)
    lo = min(-1.0, math.floor(float(c.min())))
    hi = max(1.0, math.ceil(float(c.max()))) if hi_m is None else hi_m
    edges = np.linspace(lo, hi, max(1, round((hi - lo) / width_m)) + 1)
    counts, _ = np.histogram(np.clip(c, edges[0], edges[-1]), edges)
    return {"edges_m": edges.tolist(), "counts": [int(n) for n in counts]}


def summary_stats(r: ClearanceResult) -> dict[str, Any]:
    """Entries, minimum clearance [m] and its index, quantiles, coverage and wall time of ``r``."""
    c = r.min_clearance_m
    k = int(np.argmin(c))
    return {
        "encounters": len(c),
        "entries": r.entries,
        "below_zero": int(np.sum(c < 0)),
        "min_clearance_m": float(c[k]),
        "worst_index": k,
        "clearance_quantiles_m": {
            f"p{q}": float(np.quantile(c, q / 100)) for q in (1, 5, 25, 50, 75, 95)
        },
        "passed_all_obstacles": int(r.passed.sum()),
        "wall_s": r.wall_s,
    }


def scenario_parameters(sc: ScenarioSet, i: int, r: ClearanceResult) -> dict[str, Any]:
    """Parameters of scenario i (SI units, degrees in ``_deg`` keys) and its clearance."""
    sub = sc.subset([i]).to(torch.float64)
    finite = torch.isfinite(sub.path.start[0])
    pieces = int(finite.sum())
    curved = bool((sub.path.curvature[0][finite] != 0).any())
    kind = "waypoints" if pieces > 1 else ("circle" if curved else "line")
    point, tangent = sub.path.evaluate(sub.theta0)
    normal = torch.stack((-tangent[:, 1], tangent[:, 0]), dim=-1)
    offset = float(((sub.start - point) * normal).sum())
    heading = float(ssa(sub.heading - torch.atan2(tangent[:, 1], tangent[:, 0]))[0])
    cur = sub.current[0]
    obstacles = {tuple(o) for o in sub.obstacles[0].tolist()}
    return {
        "index": i,
        "label": sc.labels[i],
        "path": kind,
        "obstacles": len(obstacles),
        "radii_m": sorted(o[2] for o in obstacles),
        "start_offset_m": offset,
        "heading_offset_deg": math.degrees(heading),
        "speed_mps": float(sub.speed[0]),
        "surge_force_n": float(sub.surge_force[0]),
        "current_mps": float(cur.norm()),
        "current_direction_deg": math.degrees(math.atan2(float(cur[1]), float(cur[0]))),
        "min_clearance_m": float(r.min_clearance_m[i]),
        "time_s": float(r.time_s[i]),
    }


@dataclass
class MarginSearch:
    """Outcome of :func:`find_margin`.

    Attributes:
        margin_m: the smallest margin found with zero entries [m] (the upper end of the final
            bracket); None if no grid value had zero entries.
        lower_m: the largest margin known to have entries (lower end of the bracket) [m].
        history: every evaluation ``{"margin_m", "entries", "min_clearance_m"}`` in order.
    """

    margin_m: float | None
    lower_m: float | None
    history: list[dict[str, float]] = field(default_factory=list)


def find_margin(
    evaluate: Callable[[float], tuple[int, float]],
    grid: Sequence[float],
    tol_m: float = 0.01,
    max_evaluations: int = 40,
) -> MarginSearch:
    """Smallest guidance margin [m] with zero entries: a grid, then bisection.

    The grid (ascending) is evaluated until the first value with zero entries (``hi``); the
    previous grid value (``lo``, with entries) and ``hi`` are then bisected until
    ``hi − lo < tol_m``. Entries need not be monotone in the margin: the result is the smallest
    safe margin on the bisection path, and ``lo`` (with entries) lies less than ``tol_m`` below.

    Args:
        evaluate: margin [m] → (number of entries, minimum clearance [m]).
        grid: ascending margins [m] (the first is usually 0).
        tol_m: bracket width at which the bisection stops [m].
        max_evaluations: bound on the calls of ``evaluate``.
    """

    def f(m: float) -> tuple[int, float]:
        entries, c = evaluate(m)
        log.info("margin %.4g m: %d entries, min clearance %.4g m", m, entries, c)
        return int(entries), float(c)

    search = smallest_safe_on_grid(
        f, lambda r: r[0] == 0, grid, tol_m, max_evaluations, name="find_margin"
    )
    history: list[dict[str, float]] = [
        {"margin_m": m, "entries": entries, "min_clearance_m": c}
        for m, (entries, c) in search.history
    ]
    return MarginSearch(search.value, search.lower, history)
