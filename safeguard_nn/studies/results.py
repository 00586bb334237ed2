"""The results of the paper's comparison (Figs. 5–6) as plain data.

:mod:`safeguard_nn.studies.paper_comparison` computes them and
:mod:`safeguard_nn.studies.figures` draws them; both import this module, not each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from safeguard_nn.scoring.metrics import Array

__all__ = ["ComparisonResult", "VariantResult"]


@dataclass
class VariantResult:
    """One simulated variant: its table row and its ``trajectories.npz`` arrays."""

    row: dict[str, Any]
    arrays: dict[str, Array]


@dataclass
class ComparisonResult:
    """Outcome of :func:`safeguard_nn.studies.paper_comparison.paper_comparison`.

    Attributes:
        speed_mps: the steady surge speed [m/s].
        a_min: the smallest safe a found by bisection [m].
        a_values: the ten (or ``count``) a values [m].
        bisection: every bisection evaluation ``{"a": m, "min_clearance_m": m}`` in order.
        tanh: one :class:`VariantResult` per a value.
        learned: the learned σ's result.
    """

    speed_mps: float
    a_min: float
    a_values: list[float]
    bisection: list[dict[str, float]]
    tanh: list[VariantResult]
    learned: VariantResult
    meta: dict[str, Any] = field(default_factory=dict)

    def rows(self) -> list[dict[str, Any]]:
        """The table rows: the tanh variants in order of a, then the learned σ."""
        return [v.row for v in self.tanh] + [self.learned.row]
