"""Run tracking for training: TensorBoard scalars/figures/hparams and a progress bar."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from safeguard_nn.config.schema import NeuralSaturationConfig, SaturationConfig, TrainConfig
from safeguard_nn.plotting.plots import plot_sigma_surface, plot_trajectories
from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.vehicles.trajectory import Trajectory

log = logging.getLogger(__name__)

__all__ = ["TrainLogger", "hparams_of"]


def _network(s: SaturationConfig) -> dict[str, Any]:
    """The network's bound and seed (a tanh has none)."""
    if isinstance(s, NeuralSaturationConfig):
        return {"saturation.a_max": float(s.a_max), "saturation.seed": int(s.seed)}
    return {}


def hparams_of(cfg: TrainConfig) -> dict[str, Any]:
    """The run's main hyper-parameters as a flat dict for TensorBoard's HPARAMS tab."""
    return {
        "vehicle": str(cfg.vehicle.name),
        "scenario": str(cfg.scenario.name),
        **_network(cfg.saturation),
        "guidance.lookahead_m": float(cfg.guidance.lookahead_m),
        "guidance.mu": float(cfg.guidance.mu),
        "guidance.safety_margin_m": float(cfg.guidance.safety_margin_m),
        "loss.c1": float(cfg.loss.c1),
        "loss.c2": float(cfg.loss.c2),
        "loss.c3": float(cfg.loss.c3),
        "loss.turn_rate_unit": str(cfg.loss.turn_rate_unit),
        "sim.horizon_s": float(cfg.sim.horizon_s),
        "sim.method": str(cfg.sim.method),
        "seed": int(cfg.seed),
    }


class TrainLogger:
    """Writes per-iteration scalars (and figures every ``logger.figure_every`` iterations)."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, total: int, initial: int = 0) -> None:
        self.cfg = cfg
        self.every = int(cfg.logger.figure_every)
        self.writer = (
            SummaryWriter(log_dir=str(run_dir / "tensorboard")) if cfg.logger.tensorboard else None
        )
        self.bar = tqdm(
            total=total, initial=initial, desc="train", unit="it", disable=not cfg.logger.progress
        )

    def log_iteration(
        self, it: int, metrics: dict[str, float], traj: Trajectory, setup: Any, sat: Saturation
    ) -> None:
        """Log one completed iteration ``it`` (0-based)."""
        self.bar.update(1)
        self.bar.set_postfix(loss=f"{metrics['loss/total']:.4g}")
        parts = "objective" if "objective/cross_track" in metrics else "loss"
        log.info(
            "iteration %d: loss %.6g (cross-track %.4g, turn-rate %.4g), min clearance %.3f m",
            it,
            metrics["loss/total"],
            metrics[f"{parts}/cross_track"],
            metrics[f"{parts}/turn_rate"],
            metrics["safety/min_clearance_m"],
        )
        if self.writer is None:
            return
        for tag, value in metrics.items():
            self.writer.add_scalar(tag, value, it)
        if self.every > 0 and (it % self.every == 0):
            fig = plot_trajectories(
                traj.p.detach(), setup.scenarios.obstacles, traj.nominal, f"iteration {it}"
            )
            self.writer.add_figure("figures/trajectories", fig, it)
            self.writer.add_figure("figures/sigma_surface", plot_sigma_surface(sat), it)
            plt.close("all")
        self.writer.flush()

    def close(self, metrics: dict[str, float], status: str) -> None:
        """Write hparams with the final metrics and close the writer and the progress bar."""
        self.bar.close()
        if self.writer is None:
            return
        if metrics:
            final = {f"final/{k}": v for k, v in metrics.items() if math.isfinite(v)}
            self.writer.add_hparams(hparams_of(self.cfg), final, run_name=".")
        self.writer.add_text("status", status)
        self.writer.close()
