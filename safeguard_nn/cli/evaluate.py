"""Evaluate a guidance variant on a scenario set: ``safeguard-evaluate [hydra overrides]`` (or
``python evaluate.py``).

A thin entry point over :func:`safeguard_nn.evaluation.evaluator.evaluate`; see
docs/configuration.md and docs/encounters.md. The configs are the package's ``safeguard_nn/conf``
and the default ``checkpoint=pretrained/otter.ckpt`` is the shipped model
(:func:`safeguard_nn.saturation.checkpoint.resolve_checkpoint`), so it works from any directory.
A single run ends with its run directory, the files written there and how to look at them.
Examples::

    safeguard-evaluate                                          # the shipped model
    safeguard-evaluate saturation=tanh saturation.a=3.0 checkpoint=null
    safeguard-evaluate saturation=neural saturation.seed=1 checkpoint=null vehicle=unicycle
    safeguard-evaluate scenario=file scenario.path=conf/encounters/example.yaml
"""

from __future__ import annotations

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from safeguard_nn.cli.run import run_cli, typed_config
from safeguard_nn.cli.sweep import evaluate_objective
from safeguard_nn.common.summary import log_run_summary
from safeguard_nn.config.composition import CONF_DIR
from safeguard_nn.config.schema import EvaluateConfig, register_configs
from safeguard_nn.evaluation.evaluator import EvaluationResult, evaluate

register_configs()

# CONF_DIR is absolute for the reason given in cli/train.py.

__all__ = ["CONF_DIR", "console", "main"]


@hydra.main(config_path=str(CONF_DIR), config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> float:
    """Run one evaluation; returns its total loss 𝓛 (eq. 28; for Hydra sweepers, docs/sweeps.md)."""
    hydra_cfg = HydraConfig.get()

    def job() -> EvaluationResult:
        return evaluate(typed_config(cfg, EvaluateConfig), hydra_cfg.runtime.output_dir)

    result = run_cli(job)
    if hydra_cfg.mode != RunMode.MULTIRUN:
        log_run_summary(result.run_dir, "evaluate")
    return evaluate_objective(result)


def console() -> None:
    """``safeguard-evaluate``: :func:`main` without its return value (a console script's exit
    status would be the returned float)."""
    main()


if __name__ == "__main__":
    main()
