"""Issue 7, point 3: nothing is lost. Checkpoints survive SIGKILL at any moment; the outputs of
an interrupted evaluation are complete or absent."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from safeguard_nn.evaluation import evaluator as evaluation
from safeguard_nn.saturation.checkpoint import (
    FORMAT,
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
)
from safeguard_nn.training.trainer import train
from tests.entry_points import FAST
from tests.hydra_config import ROOT, compose_config

OUTPUTS = ("metrics.json", "trajectories.npz", "trajectories.png", "trajectories.pdf")


def _iteration(path: Path) -> int:
    try:
        return int(load_checkpoint(path)["iteration"])
    except CheckpointError:  # not written yet
        return -1


def test_sigkill_during_training_then_resume(tmp_path: Path) -> None:
    """SIGKILL train.py mid-run: last.ckpt loads, and a resumed run continues from it."""
    out = tmp_path / "killed"
    base = [*FAST, "vehicle=unicycle"]
    proc = subprocess.Popen(
        [sys.executable, "train.py", *base, "optim.max_iterations=200", f"hydra.run.dir={out}"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    try:
        deadline = time.time() + 240
        while _iteration(out / "last.ckpt") < 2 and time.time() < deadline:
            assert proc.poll() is None, "train.py ended before it was killed"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    state = load_checkpoint(out / "last.ckpt")
    done = int(state["iteration"])
    assert 2 <= done < 200
    assert {"model", "optimizer", "rng", "config"} <= set(state)
    cfg = compose_config(
        "train", [*base, f"optim.max_iterations={done + 2}", f"resume={out / 'last.ckpt'}"]
    )
    result = train(cfg, tmp_path / "resumed")
    assert result.status == "completed"
    assert result.iterations == done + 2
    assert load_checkpoint(tmp_path / "resumed" / "last.ckpt")["iteration"] == done + 2


def test_checkpoint_write_survives_sigkill_at_random_moments(tmp_path: Path) -> None:
    """A child rewrites a checkpoint in a loop and is SIGKILLed at random moments: the file is
    always absent (before the first write) or a complete checkpoint of one version."""
    target = tmp_path / "last.ckpt"
    rng = random.Random(0)
    versions: set[int] = set()
    for trial in range(6):
        pid = os.fork()
        if pid == 0:  # child: write forever, each version a few MB
            try:
                weights = torch.zeros(400_000, dtype=torch.float64)
                for i in range(10**9):
                    state = {"format": FORMAT, "model": {"w": weights + i}, "iteration": i}
                    save_checkpoint(target, {**state, "saturation": {}})
            finally:
                os._exit(0)
        time.sleep(0.02 + 0.3 * rng.random() if trial else 0.0)
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        if target.exists():
            state = load_checkpoint(target)
            assert bool((state["model"]["w"] == state["iteration"]).all())
            versions.add(int(state["iteration"]))
    assert versions, "the child never completed a write"
    finals = [p for p in tmp_path.iterdir() if not p.name.endswith(".tmp")]
    assert finals == [target]  # only hidden temporary files besides the checkpoint


@pytest.mark.parametrize("where", ["atomic_write_bytes", "atomic_write_text"])
def test_interrupted_evaluation_leaves_all_or_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    """A previous complete run in the folder; the next one fails while writing: no outputs at
    all remain (not the old ones mixed with new ones), and no temporary files."""
    cfg = compose_config("evaluate", [*FAST, "saturation=tanh", "checkpoint=null"])
    evaluation.evaluate(cfg, tmp_path)
    assert all((tmp_path / name).exists() for name in OUTPUTS)
    real = getattr(evaluation, where)
    calls = {"n": 0}

    def fail_midway(*args: object, **kwargs: object) -> object:
        calls["n"] += 1
        if calls["n"] == 2 or where != "atomic_write_bytes":
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(evaluation, where, fail_midway)
    tb_cfg = compose_config("evaluate", [*FAST[:-1], "saturation=tanh", "checkpoint=null"])
    result = evaluation.evaluate(tb_cfg, tmp_path)
    assert result.status == "interrupted"
    left = sorted(p.name for p in tmp_path.iterdir())
    assert not set(left) & {*OUTPUTS, "tensorboard"}, left
    assert not [n for n in left if n.endswith(".tmp")], left
    monkeypatch.setattr(evaluation, where, real)
    evaluation.evaluate(cfg, tmp_path)  # and the next run writes a complete set again
    with np.load(tmp_path / "trajectories.npz") as z:
        assert z["p"].shape[0] == 9
