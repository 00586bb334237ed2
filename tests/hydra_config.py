"""Compose the project's *real* Hydra configs for tests, and shrink them for speed."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig

from safeguard_nn.config.schema import register_configs

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"

#: Overrides that shrink a run to seconds: short horizon, coarse step, no figures/progress bar.
SHRINK = [
    "sim.horizon_s=2.0",
    "sim.samples=11",
    "sim.step_s=0.1",
    "sim.compile=false",
    "logger.progress=false",
    "logger.figure_every=0",
]


def compose_config(
    name: str = "train", overrides: list[str] | None = None, return_hydra_config: bool = False
) -> DictConfig:
    """Compose ``conf/<name>.yaml`` with ``overrides`` exactly as the entry point would.

    ``return_hydra_config=True`` keeps the ``hydra`` node (launcher, sweeper, callbacks).
    """
    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(
            config_name=name,
            overrides=list(overrides or []),
            return_hydra_config=return_hydra_config,
        )
