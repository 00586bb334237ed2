"""Train the neural saturation a_φ: ``safeguard-train [hydra overrides]`` (or ``python train.py``).

A thin entry point over :func:`safeguard_nn.training.trainer.train`; see docs/configuration.md and,
for sweeps (``-m``, joblib, SLURM, Optuna), docs/sweeps.md. The configs are the package's
``safeguard_nn/conf`` (:data:`CONF_DIR`), so the command works
from any directory. A single run ends with its run directory, the files written there and how to
look at them (:mod:`safeguard_nn.common.summary`).
"""

from __future__ import annotations

import logging

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from safeguard_nn.cli.run import run_cli, typed_config
from safeguard_nn.cli.sweep import train_objective
from safeguard_nn.common.summary import log_run_summary
from safeguard_nn.config.composition import CONF_DIR
from safeguard_nn.config.schema import TrainConfig, register_configs
from safeguard_nn.errors import TrainingError
from safeguard_nn.training.trainer import TrainResult, train

register_configs()

# CONF_DIR (the package's Hydra configs, package data) is absolute: that keeps Hydra's
# file-based config source of the former root scripts; ``config_path="../conf"`` would make it
# a ``pkg://`` source, which Hydra refuses for a folder without ``__init__.py``.
log = logging.getLogger("safeguard_nn")

__all__ = ["CONF_DIR", "console", "main"]


@hydra.main(config_path=str(CONF_DIR), config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> float:
    """Run one training job; returns its lowest total loss (for Hydra sweepers, docs/sweeps.md).

    In a multirun a diverged training returns NaN instead of ending the whole sweep.
    """
    hydra_cfg = HydraConfig.get()

    def job() -> TrainResult | None:
        typed = typed_config(cfg, TrainConfig)
        try:
            return train(typed, hydra_cfg.runtime.output_dir)
        except TrainingError as err:
            if hydra_cfg.mode != RunMode.MULTIRUN:
                raise
            log.error("%s (this job returns NaN)", err)
            return None

    result = run_cli(job)
    value = train_objective(result)
    log.info("returning best total loss %.6g", value)
    if result is not None and result.rank == 0 and hydra_cfg.mode != RunMode.MULTIRUN:
        log_run_summary(result.run_dir, "train")
    return value


def console() -> None:
    """``safeguard-train``: :func:`main` without its return value (a console script's exit status
    would be the returned float)."""
    main()


if __name__ == "__main__":
    main()
