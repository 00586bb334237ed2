"""Evaluate a guidance variant on a scenario set: ``python evaluate.py [hydra overrides]``.

A thin entry point over :func:`safeguard_nn.evaluation.evaluator.evaluate`; see docs/configuration.md and
docs/encounters.md. Examples::

    python evaluate.py                                          # the shipped model
    python evaluate.py saturation=tanh saturation.a=3.0 checkpoint=null
    python evaluate.py saturation=neural saturation.seed=1 checkpoint=null vehicle=unicycle
    python evaluate.py scenario=file scenario.path=conf/encounters/example.yaml
"""

from __future__ import annotations

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from safeguard_nn.cli.run import run_cli
from safeguard_nn.cli.sweep import configure_threads, evaluate_objective
from safeguard_nn.config.schema import register_configs
from safeguard_nn.evaluation.evaluator import EvaluationResult, evaluate

register_configs()


@hydra.main(config_path="conf", config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> float:
    """Run one evaluation; returns its total loss 𝓛 (eq. 28; for Hydra sweepers, docs/sweeps.md)."""

    def job() -> EvaluationResult:
        configure_threads(cfg)
        return evaluate(cfg, HydraConfig.get().runtime.output_dir)

    return evaluate_objective(run_cli(job))


if __name__ == "__main__":
    main()
