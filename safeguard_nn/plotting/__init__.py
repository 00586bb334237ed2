"""Matplotlib figures of trajectories and of the σ surface (North up, East right)."""

from safeguard_nn.plotting.plots import plot_sigma_surface, plot_trajectories

__all__ = ["plot_sigma_surface", "plot_trajectories"]
