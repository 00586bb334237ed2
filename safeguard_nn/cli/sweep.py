"""Hydra sweeps: the objective values that ``train.py`` / ``evaluate.py`` return, torch threads,
and a callback that records every job's return value (docs/sweeps.md).

- :func:`train_objective` / :func:`evaluate_objective`: the float a sweeper (e.g. Optuna)
  minimises; NaN where the run has no value (Optuna marks such a trial as failed).
- :func:`configure_threads`: ``torch_threads=K`` sets torch's intra-op threads of a job.
- :class:`ReturnRecorder`: a Hydra callback (``hydra.callbacks.job_return`` in ``conf/train.yaml``
  and ``conf/evaluate.yaml``) that writes ``job_return.json`` into the output folder of every
  multirun job; :func:`collect_returns` reads them back for a whole sweep.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from hydra.core.utils import JobReturn, JobStatus
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from safeguard_nn.common.files import atomic_write_text
from safeguard_nn.config.schema import RunConfig

if TYPE_CHECKING:
    from safeguard_nn.evaluation.evaluator import EvaluationResult
    from safeguard_nn.training.trainer import TrainResult

log = logging.getLogger(__name__)

__all__ = [
    "RETURN_FILE",
    "ReturnRecorder",
    "collect_returns",
    "configure_threads",
    "evaluate_objective",
    "train_objective",
]

#: Name of the per-job file written by :class:`ReturnRecorder`.
RETURN_FILE = "job_return.json"


def _finite_or_nan(value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return math.nan
    return x if math.isfinite(x) else math.nan


def train_objective(result: TrainResult | None) -> float:
    """The value ``train.py`` returns: the lowest total loss (28) of the run.

    That is the loss of the weights in ``best.ckpt`` (evaluated on the training scenarios with
    the configured loss weights). The loss of the last iteration is in ``result.metrics`` as
    ``loss/total``; it belongs to the weights *before* the last Adam step, so no file holds a
    model with a loss known to be lower than ``best_loss``. NaN when there is no value: no
    iteration ran, or the training diverged (``result`` None).
    """
    if result is None:
        return math.nan
    return _finite_or_nan(result.best_loss)


def evaluate_objective(result: EvaluationResult) -> float:
    """The value ``evaluate.py`` returns: 𝓛 of eq. (28), ``summary.loss_sum.total`` of
    ``metrics.json`` (NaN if undefined)."""
    total = result.metrics.get("summary", {}).get("loss_sum", {}).get("total")
    return _finite_or_nan(total)


def configure_threads(cfg: RunConfig) -> int:
    """Apply ``torch_threads`` (null: keep torch's default) and return the thread count in use.

    Under ``hydra/launcher=joblib`` each job runs in a loky worker process whose
    ``OMP_NUM_THREADS`` joblib sets to ``cpu_count // n_jobs``, which torch adopts; set
    ``torch_threads`` to override that (e.g. ``torch_threads=1`` for many small jobs).
    """
    if cfg.torch_threads is not None:  # range: validate_config
        torch.set_num_threads(int(cfg.torch_threads))
    n = torch.get_num_threads()
    log.info("torch intra-op threads: %d", n)
    return n


def _jsonable(value: Any) -> Any:
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return repr(value)


class ReturnRecorder(Callback):
    """Hydra callback: write ``job_return.json`` into each multirun job's output folder.

    The file holds ``{"job_num", "overrides", "status", "return_value", "error"}``;
    ``return_value`` is the float the task function returned (null if NaN or failed). Single
    runs (no ``-m``) are left alone. Hydra runs ``on_job_end`` in the job's own process, so this
    works with the basic, joblib and submitit launchers alike.
    """

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        """Record ``job_return`` (called by Hydra after the task function)."""
        hydra_cfg = config.get("hydra")
        if hydra_cfg is None or hydra_cfg.get("mode") != RunMode.MULTIRUN:
            return
        completed = job_return.status == JobStatus.COMPLETED
        value = job_return._return_value  # the property re-raises a failed job's exception
        record = {
            "job_num": int(OmegaConf.select(config, "hydra.job.num", default=-1)),
            "overrides": list(job_return.overrides or []),
            "status": "completed" if completed else "failed",
            "return_value": _jsonable(value) if completed else None,
            "error": None if completed else repr(value),
        }
        out = Path(str(hydra_cfg.runtime.output_dir)) / RETURN_FILE
        atomic_write_text(out, json.dumps(record, indent=1) + "\n")
        log.info("job %s returned %s", record["job_num"], record["return_value"])


def collect_returns(sweep_dir: str | Path) -> list[dict[str, Any]]:
    """Every ``job_return.json`` under a sweep folder, sorted by job number.

    Each record gets a ``dir`` entry (the job's folder). Useful to rank a finished sweep::

        best = min(
            (r for r in collect_returns("multirun/...") if r["return_value"] is not None),
            key=lambda r: r["return_value"],
        )
    """
    records = []
    for path in Path(sweep_dir).rglob(RETURN_FILE):
        with path.open() as fh:
            record: dict[str, Any] = json.load(fh)
        record["dir"] = str(path.parent)
        records.append(record)
    return sorted(records, key=lambda r: (r.get("job_num", -1), r["dir"]))
