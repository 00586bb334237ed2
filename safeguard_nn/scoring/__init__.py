"""What a simulated run is worth: the loss (25)–(28) (:mod:`safeguard_nn.scoring.loss`) and the
per-scenario metrics of ``metrics.json`` (:mod:`safeguard_nn.scoring.metrics`).
"""

from safeguard_nn.scoring.loss import LossBreakdown, LossWeights, closed_loop_loss, evaluate_loss
from safeguard_nn.scoring.metrics import scenario_metrics, summarize

__all__ = [
    "LossBreakdown",
    "LossWeights",
    "closed_loop_loss",
    "evaluate_loss",
    "scenario_metrics",
    "summarize",
]
