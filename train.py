"""Train the neural saturation a_φ: ``python train.py [hydra overrides]``.

A thin entry point over :func:`safeguard_nn.training.train`; see docs/configuration.md.
"""

from __future__ import annotations

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from safeguard_nn.cli import run_cli
from safeguard_nn.config import register_configs
from safeguard_nn.training import train

register_configs()


@hydra.main(config_path="conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> float:
    """Run one training job; returns the final total loss (for Hydra sweepers)."""
    result = run_cli(lambda: train(cfg, HydraConfig.get().runtime.output_dir))
    return float(result.metrics.get("loss/total", float("nan")))


if __name__ == "__main__":
    main()
