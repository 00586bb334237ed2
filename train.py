"""Train the neural saturation a_φ: ``python train.py [hydra overrides]``.

A thin entry point over :func:`safeguard_nn.training.trainer.train`; see docs/configuration.md and, for
sweeps (``-m``, joblib, SLURM, Optuna), docs/sweeps.md.
"""

from __future__ import annotations

import logging

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from safeguard_nn.cli.run import run_cli
from safeguard_nn.cli.sweep import configure_threads, train_objective
from safeguard_nn.config.schema import register_configs
from safeguard_nn.errors import TrainingError
from safeguard_nn.training.trainer import TrainResult, train

register_configs()
log = logging.getLogger("safeguard_nn")


@hydra.main(config_path="conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> float:
    """Run one training job; returns its lowest total loss (for Hydra sweepers, docs/sweeps.md).

    In a multirun a diverged training returns NaN instead of ending the whole sweep.
    """
    hydra_cfg = HydraConfig.get()

    def job() -> TrainResult | None:
        configure_threads(cfg)
        try:
            return train(cfg, hydra_cfg.runtime.output_dir)
        except TrainingError as err:
            if hydra_cfg.mode != RunMode.MULTIRUN:
                raise
            log.error("%s (this job returns NaN)", err)
            return None

    value = train_objective(run_cli(job))
    log.info("returning best total loss %.6g", value)
    return value


if __name__ == "__main__":
    main()
