"""Hydra sweeps: the objective values that ``train.py`` / ``evaluate.py`` return, torch threads,
and a callback that records every job's return value (docs/sweeps.md).

- :func:`train_objective` / :func:`evaluate_objective`: the float a sweeper (e.g. Optuna)
  minimises; NaN where the run has no value (Optuna marks such a trial as failed).
- :func:`configure_threads`: ``torch_threads=K`` sets torch's intra-op threads of a job.
- :class:`ReturnRecorder`: a Hydra callback (``hydra.callbacks.job_return`` in ``conf/train.yaml``
  and ``conf/evaluate.yaml``) that writes ``job_return.json`` into the output folder of every
  multirun job; :func:`collect_returns` reads them back for a whole sweep.
- :class:`ReferenceObjective`: the same callback for ``train.py`` sweeps that change the loss
  itself (Optuna over the loss weights): each job returns the loss of its ``best.ckpt`` under
  one fixed set of reference weights, so the values of different jobs can be compared.
- :func:`ray_worker_setup`: the Ray worker hook of ``hydra/launcher=ray_cluster`` (the workers
  start in the driver's working directory).
"""

from __future__ import annotations

import copy
import json
import logging
import math
import os
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from hydra.core.utils import JobReturn, JobStatus
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf, open_dict, read_write

from safeguard_nn.assembly.build import build_setup
from safeguard_nn.common.files import atomic_write_text
from safeguard_nn.config.composition import to_typed
from safeguard_nn.config.schema import LossConfig, RunConfig, TrainConfig
from safeguard_nn.errors import SafeguardError
from safeguard_nn.saturation.checkpoint import load_checkpoint
from safeguard_nn.scoring.loss import LossWeights, evaluate_loss

if TYPE_CHECKING:
    from safeguard_nn.evaluation.evaluator import EvaluationResult
    from safeguard_nn.training.trainer import TrainResult

log = logging.getLogger(__name__)

__all__ = [
    "RAY_CWD_ENV",
    "RETURN_FILE",
    "ReferenceObjective",
    "ReturnRecorder",
    "collect_returns",
    "configure_threads",
    "evaluate_objective",
    "ray_worker_setup",
    "train_objective",
]

#: Name of the per-job file written by :class:`ReturnRecorder`.
RETURN_FILE = "job_return.json"

#: Environment variable with the driver's working directory for :func:`ray_worker_setup`.
RAY_CWD_ENV = "SAFEGUARD_NN_RAY_CWD"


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
    if cfg.torch_threads is not None:  # range: RunConfig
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


def _is_multirun(config: DictConfig) -> bool:
    hydra_cfg = config.get("hydra")
    return hydra_cfg is not None and hydra_cfg.get("mode") == RunMode.MULTIRUN


class ReturnRecorder(Callback):
    """Hydra callback: write ``job_return.json`` into each multirun job's output folder.

    The file holds ``{"job_num", "overrides", "status", "return_value", "error"}``;
    ``return_value`` is the float the task function returned (null if NaN or failed). Single
    runs (no ``-m``) are left alone. Hydra runs ``on_job_end`` in the job's own process, so this
    works with the basic, joblib, submitit and Ray launchers alike.
    """

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        """Record ``job_return`` (called by Hydra after the task function)."""
        if _is_multirun(config):
            self._write(config, job_return, {})

    def _write(self, config: DictConfig, job_return: JobReturn, extra: dict[str, Any]) -> None:
        completed = job_return.status == JobStatus.COMPLETED
        value = job_return._return_value  # the property re-raises a failed job's exception
        record = {
            "job_num": int(OmegaConf.select(config, "hydra.job.num", default=-1)),
            "overrides": list(job_return.overrides or []),
            "status": "completed" if completed else "failed",
            "return_value": _jsonable(value) if completed else None,
            "error": None if completed else repr(value),
            **extra,
        }
        out = Path(str(config.hydra.runtime.output_dir)) / RETURN_FILE
        atomic_write_text(out, json.dumps(record, indent=1) + "\n")
        log.info("job %s returned %s", record["job_num"], record["return_value"])


class ReferenceObjective(ReturnRecorder):
    """Hydra callback for ``train.py`` sweeps over the loss itself: each job returns the loss
    (28) of its ``checkpoint`` (``best.ckpt``) under fixed reference weights ``loss``.

    A job that trains with other weights (``loss.c1``, ``loss.c2``, ...) returns a loss of
    another yardstick, so sweepers (Optuna) cannot rank such jobs by it. This callback, set as
    ``hydra.callbacks.job_return`` (conf/experiment/sweep_loss_weights_optuna.yaml), replaces the
    value the job returns to the sweeper, after the training and in the job's own process, by
    𝓛 of the checkpoint's weights with the weights ``loss`` (missing keys: the defaults of
    ``conf/loss/paper.yaml``), simulated with the job's own scenario set and ``sim`` settings
    (keep those fixed across the sweep). The scenario set is the one the config builds: the
    training set itself for fixed sets; for ``scenario=mixed_train`` and
    ``scenario.randomise_current`` the set without the per-iteration redraws.

    ``job_return.json`` then holds the reference loss as ``return_value`` and the job's own
    return (its best total loss with its own weights) as ``best_loss``. The value is NaN (a
    failed trial for Optuna) where the job failed or diverged, the checkpoint is missing, or the
    reference simulation fails. Single runs are left alone.
    """

    def __init__(
        self, loss: Mapping[str, Any] | None = None, checkpoint: str = "best.ckpt"
    ) -> None:
        fields = {**asdict(LossConfig()), **dict(loss or {})}
        unknown = sorted(set(fields) - set(asdict(LossConfig())))
        if unknown:
            raise TypeError(f"unknown loss key(s) {unknown} of the reference objective")
        paper = ("c1", "c2", "c3", "turn_rate_unit", "c_entry")  # the reference is (25)-(28)
        self.weights = LossWeights(
            **{k: fields[k] for k in paper}
        )  # ValueError for a bad weight, before any job
        self.checkpoint = str(checkpoint)

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        """Replace the job's return value by its reference loss, then record both."""
        if not _is_multirun(config):
            return
        extra: dict[str, Any] = {"best_loss": None, "reference_weights": asdict(self.weights)}
        if job_return.status != JobStatus.COMPLETED:
            self._write(config, job_return, extra)
            return
        own = _finite_or_nan(job_return._return_value)
        extra["best_loss"] = _jsonable(own)
        job_return.return_value = math.nan  # Hydra only warns if this callback raises
        try:
            if math.isfinite(own):
                job_return.return_value = self.reference_loss(config)
        finally:
            self._write(config, job_return, extra)

    def reference_loss(self, config: DictConfig) -> float:
        """𝓛 of ``<job dir>/<checkpoint>`` under the reference weights (NaN: no value)."""
        path = Path(str(config.hydra.runtime.output_dir)) / self.checkpoint
        if not path.is_file():
            log.error("%s is missing: the job's reference loss is NaN", path)
            return math.nan
        task = copy.deepcopy(config)
        with read_write(task), open_dict(task):
            del task["hydra"]
        try:
            cfg = to_typed(task, TrainConfig)
            setup = build_setup(cfg)
            setup.saturation.load_state_dict(load_checkpoint(path)["model"])
            with torch.no_grad():
                _, breakdown = evaluate_loss(setup, self.weights)
        except SafeguardError as err:
            log.error("reference loss of %s: %s (the job returns NaN)", path, err)
            return math.nan
        value = _finite_or_nan(breakdown.total)
        log.info("reference loss of %s: %.6g", path, value)
        return value


def ray_worker_setup() -> None:
    """Ray ``worker_process_setup_hook`` of ``hydra/launcher=ray_cluster``: move a Ray worker
    into the driver's working directory, ``$SAFEGUARD_NN_RAY_CWD``.

    Ray starts its workers in the directory where ``ray start`` ran, so without this the
    relative paths of a sweep (``hydra.sweep.dir`` = ``multirun/...``, ``scenario.path``,
    ``checkpoint=``, ``resume=``) would resolve there. A node without that directory (no shared
    file system) keeps its own working directory, with a warning.
    """
    cwd = os.environ.get(RAY_CWD_ENV)
    if not cwd:
        return
    if os.path.isdir(cwd):
        os.chdir(cwd)
    else:
        log.warning(
            "%s=%s is not a directory on this node: staying in %s", RAY_CWD_ENV, cwd, os.getcwd()
        )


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
