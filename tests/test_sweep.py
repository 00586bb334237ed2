"""Sweeps: a 2-job joblib multirun of tiny runs, and the composed SLURM launcher config."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra.utils import instantiate

from safeguard_nn.cli.sweep import RETURN_FILE, collect_returns
from safeguard_nn.saturation.checkpoint import load_checkpoint
from tests.hydra_config import ROOT, SHRINK, compose_hydra_config


def test_joblib_sweep_runs_two_jobs_in_parallel(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    proc = subprocess.run(
        [
            sys.executable,
            "train.py",
            "-m",
            "hydra/launcher=joblib",
            "hydra.launcher.n_jobs=2",
            "torch_threads=1",
            "loss=paper",  # c2 weighs the paper's loss (25)-(28)
            "loss.c2=0.1,0.2",
            "optim.max_iterations=1",
            *SHRINK,
            f"hydra.sweep.dir={sweep}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "HYDRA_FULL_ERROR": "1"},
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Joblib.Parallel(n_jobs=2" in proc.stdout + proc.stderr
    records = collect_returns(sweep)
    assert [r["job_num"] for r in records] == [0, 1]
    for job, c2 in (("0", 0.1), ("1", 0.2)):
        state = load_checkpoint(sweep / job / "best.ckpt")
        assert f"c2: {c2}" in state["config"]
        assert (sweep / job / "tensorboard").is_dir()
        record = json.loads((sweep / job / RETURN_FILE).read_text())
        assert record["status"] == "completed"
        assert f"loss.c2={c2}" in record["overrides"]
        # the returned value is the run's best total loss, the one stored with best.ckpt
        assert record["return_value"] == pytest.approx(state["best_loss"], rel=1e-12)
        assert math.isfinite(record["return_value"])
    # c2 weighs the turn-rate excess: a larger weight gives a larger (or equal) loss
    assert records[1]["return_value"] >= records[0]["return_value"]
    assert (sweep / "multirun.yaml").is_file()


def test_slurm_launcher_composes_with_overridable_defaults() -> None:
    cfg = compose_hydra_config(
        "train",
        ["hydra/launcher=slurm", "hydra.launcher.partition=cpu", "hydra.launcher.mem_gb=16"],
    )
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("submitit_launcher.SlurmLauncher")
    assert launcher.partition == "cpu"
    assert launcher.mem_gb == 16
    assert launcher.cpus_per_task == 4
    assert launcher.timeout_min == 240
    assert launcher.array_parallelism == 32
    built = instantiate(launcher)  # no SLURM needed to build the launcher
    assert built.params["setup"] == ["export OMP_NUM_THREADS=4"]
    assert built.params["partition"] == "cpu"


def test_sweep_experiment_selects_joblib_and_its_grid() -> None:
    cfg = compose_hydra_config("train", ["experiment=sweep_loss_weights"])
    assert cfg.hydra.launcher._target_.endswith("joblib_launcher.JoblibLauncher")
    assert cfg.hydra.launcher.n_jobs == 2
    assert set(cfg.hydra.sweeper.params) == {"loss.c1", "loss.c2"}
    assert cfg.torch_threads == 1
    assert cfg.hydra.callbacks.job_return._target_ == "safeguard_nn.cli.sweep.ReturnRecorder"
