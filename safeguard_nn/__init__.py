"""safeguard_nn: learned LOS guidance with a barrier-function safety guarantee.

Implements Foseid et al., "Learning Optimal Guidance Schemes with Safety Guarantees for
Underactuated Marine Vehicles" (equation numbers in docstrings refer to that paper).

The names below are the public API; they are imported on first use, so ``import safeguard_nn``
stays cheap and a submodule import does not load the whole package. The layers behind them
(docs/architecture.md, lowest first): ``errors``, ``common`` → ``geometry`` → ``saturation``,
``guidance`` → ``vehicles``, ``export`` → ``scenarios`` → ``sim``, ``config`` (the run config as
typed data) → ``scoring`` → ``plotting`` → ``assembly`` (objects from a config) → ``training``,
``evaluation`` → ``studies``, ``gym`` → ``cli``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: public name → module that defines it
_API = {
    "ConfigError": "safeguard_nn.errors",
    "CheckpointError": "safeguard_nn.errors",
    "SimulationError": "safeguard_nn.errors",
    "TrainingError": "safeguard_nn.errors",
    "ENTRY_TOLERANCE_M": "safeguard_nn.geometry.obstacles",
    "GuidanceParameters": "safeguard_nn.guidance.law",
    "safe_guidance": "safeguard_nn.guidance.law",
    "TanhSaturation": "safeguard_nn.saturation.laws",
    "NeuralSaturation": "safeguard_nn.saturation.laws",
    "load_saturation": "safeguard_nn.saturation.checkpoint",
    "Otter": "safeguard_nn.vehicles.otter.model",
    "OtterClosedLoop": "safeguard_nn.vehicles.otter_closed_loop",
    "UnicycleClosedLoop": "safeguard_nn.vehicles.unicycle",
    "Trajectory": "safeguard_nn.vehicles.trajectory",
    "ScenarioSet": "safeguard_nn.scenarios.sets",
    "load_encounters": "safeguard_nn.scenarios.files",
    "simulate": "safeguard_nn.sim.solve",
    "run_setup": "safeguard_nn.sim.solve",
    "closed_loop_loss": "safeguard_nn.scoring.loss",
    "LossWeights": "safeguard_nn.scoring.loss",
    "load_config": "safeguard_nn.config.composition",
    "build_setup": "safeguard_nn.assembly.build",
    "train": "safeguard_nn.training.trainer",
    "evaluate": "safeguard_nn.evaluation.evaluator",
    "export_guidance": "safeguard_nn.export.artifacts",
}

__all__ = [
    "ENTRY_TOLERANCE_M",
    "CheckpointError",
    "ConfigError",
    "GuidanceParameters",
    "LossWeights",
    "NeuralSaturation",
    "Otter",
    "OtterClosedLoop",
    "ScenarioSet",
    "SimulationError",
    "TanhSaturation",
    "TrainingError",
    "Trajectory",
    "UnicycleClosedLoop",
    "__version__",
    "build_setup",
    "closed_loop_loss",
    "evaluate",
    "export_guidance",
    "load_config",
    "load_encounters",
    "load_saturation",
    "run_setup",
    "safe_guidance",
    "simulate",
    "train",
]

if TYPE_CHECKING:
    from safeguard_nn.assembly.build import build_setup
    from safeguard_nn.config.composition import load_config
    from safeguard_nn.errors import CheckpointError, ConfigError, SimulationError, TrainingError
    from safeguard_nn.evaluation.evaluator import evaluate
    from safeguard_nn.export.artifacts import export_guidance
    from safeguard_nn.geometry.obstacles import ENTRY_TOLERANCE_M
    from safeguard_nn.guidance.law import GuidanceParameters, safe_guidance
    from safeguard_nn.saturation.checkpoint import load_saturation
    from safeguard_nn.saturation.laws import NeuralSaturation, TanhSaturation
    from safeguard_nn.scenarios.files import load_encounters
    from safeguard_nn.scenarios.sets import ScenarioSet
    from safeguard_nn.scoring.loss import LossWeights, closed_loop_loss
    from safeguard_nn.sim.solve import run_setup, simulate
    from safeguard_nn.training.trainer import train
    from safeguard_nn.vehicles.otter.model import Otter
    from safeguard_nn.vehicles.otter_closed_loop import OtterClosedLoop
    from safeguard_nn.vehicles.trajectory import Trajectory
    from safeguard_nn.vehicles.unicycle import UnicycleClosedLoop


def __getattr__(name: str) -> Any:
    """Import a public name on first access (PEP 562)."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'safeguard_nn' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])
