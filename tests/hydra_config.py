"""Compose the project's *real* Hydra configs for tests, and shrink them for speed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from safeguard_nn.config.composition import compose, to_typed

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


def compose_config(name: str = "train", overrides: list[str] | None = None) -> Any:
    """``conf/<name>.yaml`` with ``overrides``, typed, exactly as the entry point builds it
    (:func:`safeguard_nn.config.composition.compose`, then
    :func:`~safeguard_nn.config.composition.to_typed`)."""
    return to_typed(compose(name, list(overrides or []), config_dir=CONF))


def compose_hydra_config(name: str = "train", overrides: list[str] | None = None) -> DictConfig:
    """The composed ``DictConfig`` with its ``hydra`` node (launcher, sweeper, callbacks)."""
    return compose(name, list(overrides or []), config_dir=CONF, return_hydra_config=True)
