"""Shared behaviour of the command-line entry points (``train.py``, ``evaluate.py``).

Expected failures (bad config values, unusable checkpoints, a diverged training or simulation)
are reported as one clear ``ERROR`` line and exit status 2 (1 for a diverged run or a failed
run-time guard, :mod:`safeguard_nn.sim.guards`) — no Python traceback, unless the environment
variable ``HYDRA_FULL_ERROR=1`` is set, in which case the exception is re-raised. A Ctrl-C that
the library turned into a clean "interrupted" result exits with 130.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable
from typing import TypeVar

from omegaconf import DictConfig

from safeguard_nn.cli.sweep import configure_threads
from safeguard_nn.config.composition import to_typed
from safeguard_nn.config.schema import RunConfig
from safeguard_nn.errors import CheckpointError, ConfigError, SimulationError, TrainingError

log = logging.getLogger("safeguard_nn")

T = TypeVar("T")
C = TypeVar("C", bound=RunConfig)

__all__ = ["run_cli", "typed_config"]


def typed_config(cfg: DictConfig, kind: type[C]) -> C:
    """The entry point's config as ``kind`` (the one conversion, which checks every value),
    with ``torch_threads`` applied: checked first, so a bad value is a config error, not torch's."""
    typed = to_typed(cfg, kind)
    configure_threads(typed)
    return typed


def run_cli(job: Callable[[], T]) -> T:
    """Run ``job`` and turn the package's expected errors into a message and an exit status."""
    try:
        result = job()
    except (ConfigError, CheckpointError, TrainingError, SimulationError) as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        log.error("%s", err)
        sys.stderr.write(f"ERROR: {err}\n")
        sys.exit(1 if isinstance(err, TrainingError | SimulationError) else 2)
    if getattr(result, "status", None) == "interrupted":
        sys.exit(130)
    return result
