"""Figures: trajectories with the obstacle (Figs. 3, 5, 6) and the σ_φ surface (Fig. 4)."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import torch
from matplotlib.figure import Figure
from torch import Tensor

from safeguard_nn.common.device import module_device
from safeguard_nn.saturation.laws import Saturation

__all__ = ["plot_sigma_surface", "plot_trajectories"]


def plot_trajectories(
    p: Tensor,
    obstacles: Tensor,
    nominal: Tensor | None = None,
    title: str = "",
    ax: plt.Axes | None = None,
    color: str | None = None,
    label: str | None = None,
    window_m: float | None = 40.0,
) -> Figure:
    """Plot NED trajectories p (N, S, 2) with East on the x-axis and North up.

    Obstacles (S, K, 3) are drawn as discs; if ``nominal`` (N, S) is given, samples outside the
    nominal set 𝒩 are marked. ``window_m`` [m] crops the view to the starts and the obstacles
    plus that margin beyond them (None: show everything).
    """
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 6))
    else:
        fig = ax.figure  # type: ignore[assignment]
    pn = p.detach().cpu().numpy()
    for s in range(pn.shape[1]):
        ax.plot(
            pn[:, s, 1], pn[:, s, 0], color=color or "C0", lw=1.0, label=label if s == 0 else None
        )
        if nominal is not None:
            ev = ~nominal[:, s].cpu().numpy()
            ax.plot(pn[ev, s, 1], pn[ev, s, 0], ".", color="C3", ms=1.5)
    discs = {tuple(o) for o in obstacles.reshape(-1, 3).cpu().tolist()}
    for n, e, r in discs:
        ax.add_patch(plt.Circle((e, n), r, color="0.6", alpha=0.6))
    if window_m is not None and discs:
        # show the encounters, not the whole (long) path: the starts and every obstacle with a
        # margin of ``window_m`` around it
        obs = np.array(sorted(discs))
        lo = np.minimum(pn[0].min(axis=0), (obs[:, :2] - obs[:, 2:]).min(axis=0)) - 5.0
        hi = (obs[:, :2] + obs[:, 2:]).max(axis=0) + window_m
        inside = (pn >= lo - window_m) & (pn <= hi)
        keep = inside.all(axis=-1)
        if keep.any():
            e_lo, e_hi = pn[..., 1][keep].min() - 2.0, pn[..., 1][keep].max() + 2.0
            ax.set_xlim(min(e_lo, lo[1]), max(e_hi, hi[1] - window_m + 5.0))
        ax.set_ylim(lo[0], hi[0])
    ax.set_aspect("equal")
    ax.set_xlabel("East [m]")
    ax.set_ylabel("North [m]")
    if title:
        ax.set_title(title)
    return fig


def plot_sigma_surface(
    saturation: Saturation,
    nu1: float = 3.2,
    nu2: float = 0.0,
    b_range: tuple[float, float] = (-20.0, 2.0),
    n: int = 121,
    offset: float = 0.0,
) -> Figure:
    """σ over B and the angle of z_obs in the body frame (Fig. 4 layout), at fixed (ν₁, ν₂).

    ``offset``: the safeguard's c = atanh(sin ē) (``safeguard=otter``: σ = tanh(B/a + c)).
    A moving-obstacle network (``saturation.inputs=moving``) is shown for a static obstacle:
    its relative-velocity inputs are −(ν₁, ν₂) in the frame (z_o, S z_o).
    """
    dtype, device = torch.float64, module_device(saturation)
    b = torch.linspace(*b_range, n, dtype=dtype, device=device)
    ang = torch.linspace(-math.pi, math.pi, n, dtype=dtype, device=device)
    bb, aa = torch.meshgrid(b, ang, indexing="ij")
    c, s = torch.cos(aa), torch.sin(aa)
    y = torch.stack((c, s, torch.full_like(aa, nu1), torch.full_like(aa, nu2)), -1)
    if saturation.y_dim > 4:  # w − ṗ = −ν (static obstacle) along z_o and S z_o
        rel = torch.stack((-(c * nu1 + s * nu2), -(-s * nu1 + c * nu2)), -1)
        y = torch.cat((y, rel), -1)
    with torch.no_grad():
        sig = saturation.to(dtype)(bb, y, offset).cpu().numpy()
    fig = plt.figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(np.degrees(aa.cpu().numpy()), bb.cpu().numpy(), sig, cmap="viridis")
    ax.set_xlabel("angle of z_obs [deg]")
    ax.set_ylabel("B [m]")
    ax.set_zlabel("σ")
    extra = f", σ(0) = {math.tanh(offset):.2f}" if offset else ""
    ax.set_title(f"σ(B, y) at ν1 = {nu1:g} m/s, ν2 = {nu2:g} m/s{extra}")
    return fig
