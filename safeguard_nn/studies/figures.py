"""The paper's Figures 1–6 as functions returning matplotlib Figures (no file I/O).

- :func:`figure_1`: safe (green) and unsafe (red) course sectors at two positions p₁, p₂ near an
  obstacle: a course z is safe where z_o(p)ᵀz ≥ σ(B(p)) (eq. 19), drawn with the package's
  :func:`~safeguard_nn.guidance.barrier`, :func:`~safeguard_nn.guidance.obstacle_direction` and
  :func:`~safeguard_nn.guidance.in_nominal_set`.
- :func:`figure_2`: tanh(B/a) (eq. 20) over B for several a.
- :func:`figure_3`: the training starts and paths with the obstacle
  (:func:`~safeguard_nn.scenarios.sets.paper_training_set`).
- :func:`figure_4`: the learned σ over B and the angle of z_obs (:func:`plot_sigma_surface`).
- :func:`figure_comparison`: Figs. 5–6 from a
  :class:`~safeguard_nn.studies.results.ComparisonResult` (plain data, so this module and
  :mod:`~safeguard_nn.studies.paper_comparison` do not import each other).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import torch
from matplotlib.colors import to_hex
from matplotlib.figure import Figure

from safeguard_nn.guidance import barrier, in_nominal_set, obstacle_direction
from safeguard_nn.plotting.plots import plot_sigma_surface, plot_trajectories
from safeguard_nn.saturation.laws import Saturation, TanhSaturation
from safeguard_nn.scenarios.sets import PAPER_OBSTACLE, paper_training_set
from safeguard_nn.studies.results import ComparisonResult

__all__ = ["figure_1", "figure_2", "figure_3", "figure_4", "figure_comparison"]

F64 = torch.float64


def figure_1(
    positions: Sequence[tuple[float, float]] = ((9.0, -3.0), (14.0, -14.0)),
    a: float = 3.0,
    obstacle: tuple[float, float, float] = PAPER_OBSTACLE,
    arc_radius_m: float = 3.0,
    n: int = 361,
) -> Figure:
    """Safe (green) and unsafe (red) course sectors at positions p_i = (north, east) [m].

    Args:
        positions: the positions p₁, p₂, … (NED, m), outside the obstacle.
        a: slope of σ(B) = tanh(B/a) [m].
        obstacle: (north, east, radius) [m].
        arc_radius_m: radius of the drawn course arcs [m].
        n: number of course samples on the circle.
    """
    sat = TanhSaturation(a)
    center = torch.tensor(obstacle[:2], dtype=F64)
    radius = torch.tensor(obstacle[2], dtype=F64)
    chi = torch.linspace(-math.pi, math.pi, n, dtype=F64)
    z = torch.stack((torch.cos(chi), torch.sin(chi)), -1)  # NED course unit vectors
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.add_patch(plt.Circle((obstacle[1], obstacle[0]), obstacle[2], color="0.6", alpha=0.6))
    for i, (pn, pe) in enumerate(positions, start=1):
        p = torch.tensor([pn, pe], dtype=F64)
        b = barrier(p, center, radius)
        z_o = obstacle_direction(p, center)
        safe = in_nominal_set(z, z_o.expand_as(z), sat(b).expand(n)).numpy()
        arc = p.numpy() + arc_radius_m * z.numpy()
        for ok, colour in ((True, "tab:green"), (False, "tab:red")):
            seg = np.where(safe == ok, arc[:, 1], np.nan)
            ax.plot(seg, np.where(safe == ok, arc[:, 0], np.nan), color=colour, lw=3)
        ax.plot(pe, pn, "ko", ms=4)
        ax.annotate(f"$p_{i}$", (pe, pn), textcoords="offset points", xytext=(5, -12))
        ax.plot([pe, obstacle[1]], [pn, obstacle[0]], ":", color="0.3", lw=0.8)
    ax.plot([], [], color="tab:green", lw=3, label=r"safe: $z_o^\top z \geq \sigma(B)$")
    ax.plot([], [], color="tab:red", lw=3, label="unsafe")
    ax.set_aspect("equal")
    ax.set_xlabel("East [m]")
    ax.set_ylabel("North [m]")
    ax.legend(loc="lower right")
    ax.set_title(f"Safe course sectors, σ = tanh(B/{a:g} m)")
    return fig


def figure_2(
    a_values: Sequence[float] = (1.0, 2.0, 3.0, 5.0, 8.0),
    b_range: tuple[float, float] = (-20.0, 2.0),
) -> Figure:
    """σ(B) = tanh(B/a) over B [m] for several a [m] (eq. 20)."""
    b = torch.linspace(*b_range, 400, dtype=F64)
    fig, ax = plt.subplots(figsize=(6, 4))
    for a in a_values:
        ax.plot(b.numpy(), TanhSaturation(a)(b).numpy(), label=f"a = {a:g} m")
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.axvline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel("B [m]")
    ax.set_ylabel("σ(B)")
    ax.legend()
    ax.set_title("tanh(B/a)")
    return fig


def figure_3(length_m: float = 45.0) -> Figure:
    """The paper's training starts (dots) and straight paths (lines, ``length_m`` long) [m]."""
    sc = paper_training_set(lambda f: f / 100.0)  # speeds do not enter the drawing
    fig, ax = plt.subplots(figsize=(5, 6))
    starts = torch.unique(sc.start, dim=0).numpy()
    for n0, e0 in starts:
        ax.plot([e0, e0], [n0, n0 + length_m], "--", color="0.4", lw=0.8)
    ax.plot(starts[:, 1], starts[:, 0], "ko", ms=4, label="starts")
    n, e, r = PAPER_OBSTACLE
    ax.add_patch(plt.Circle((e, n), r, color="0.6", alpha=0.6, label="obstacle"))
    ax.set_aspect("equal")
    ax.set_xlabel("East [m]")
    ax.set_ylabel("North [m]")
    ax.legend(loc="upper right")
    ax.set_title(f"Training set: {len(starts)} starts × 9 surge forces")
    return fig


def figure_4(
    saturation: Saturation, nu1: float = 3.2, nu2: float = 0.0, offset: float = 0.0
) -> Figure:
    """The learned σ over B and the angle of z_obs at ν₁, ν₂ [m/s] (Fig. 4); ``offset`` is the
    Otter safeguard's c = atanh(sin ē) (0: the paper's σ)."""
    return plot_sigma_surface(saturation, nu1=nu1, nu2=nu2, offset=offset)


def figure_comparison(
    result: ComparisonResult,
    title: str | None = None,
    north_range_m: tuple[float, float] = (-2, 60),
) -> Figure:
    """Figs. 5–6: tanh trajectories (blues, light = small a) and the learned σ (red).

    ``north_range_m``: the plotted North range [m] (the runs go on far past the obstacle).
    """
    fig, ax = plt.subplots(figsize=(6, 7))
    cmap = matplotlib.colormaps["Blues"]
    k = len(result.tanh)
    for i, v in enumerate(result.tanh):
        p = torch.from_numpy(np.swapaxes(v.arrays["p"], 0, 1))
        colour = to_hex(cmap(0.35 + 0.6 * i / max(k - 1, 1)))
        label = (
            f"tanh, a = {result.a_values[0]:.2f} … {result.a_values[-1]:.2f} m" if i == 0 else None
        )
        plot_trajectories(
            p, torch.from_numpy(v.arrays["obstacles"]), ax=ax, color=colour, label=label
        )
    pl = torch.from_numpy(np.swapaxes(result.learned.arrays["p"], 0, 1))
    obstacles = torch.from_numpy(result.learned.arrays["obstacles"])
    plot_trajectories(pl, obstacles, ax=ax, color="tab:red", label="learned σ_φ")
    for line in ax.lines[-pl.shape[1] :]:
        line.set_linewidth(1.6)
    ax.set_ylim(*north_range_m)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize="small")
    ax.set_title(title or f"{result.speed_mps:g} m/s: learned σ_φ vs tanh(B/a)")
    return fig
