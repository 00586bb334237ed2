"""Training: TensorBoard scalars, checkpoints, bit-identical resume, SIGINT, unsafe pickles."""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from safeguard_nn.errors import CheckpointError, TrainingError
from safeguard_nn.saturation.checkpoint import load_checkpoint, save_checkpoint
from safeguard_nn.training.trainer import learning_rates, train
from tests.conftest import default_sigint
from tests.hydra_config import ROOT, SHRINK, compose_config

TAGS = [
    "loss/total",
    "loss/cross_track",
    "loss/turn_rate",
    "safety/min_clearance_m",
    "safety/entered",
    "train/grad_norm",
    "train/lr",
    "train/iteration_s",
]


def run_train(args: list[str], **kw: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "train.py", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "HYDRA_FULL_ERROR": "0"},
        **kw,  # type: ignore[arg-type]
    )


def test_schedule_is_the_papers_phases() -> None:
    lrs = learning_rates(compose_config("train"))
    assert lrs == [0.05] * 30 + [0.01] * 100
    assert learning_rates(compose_config("train", ["optim.max_iterations=32"]))[-3:] == [
        0.05,
        0.01,
        0.01,
    ]


def test_train_py_writes_scalars_and_checkpoints(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = run_train(
        ["optim.max_iterations=2", *SHRINK, "logger.figure_every=1", f"hydra.run.dir={out}"]
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    ea = EventAccumulator(str(out / "tensorboard"))
    ea.Reload()
    assert {"figures/trajectories", "figures/sigma_surface"} <= set(ea.Tags()["images"])
    assert [e.step for e in ea.Images("figures/sigma_surface")] == [0, 1]
    scalars = ea.Tags()["scalars"]
    for tag in TAGS:
        assert tag in scalars, tag
        assert [e.step for e in ea.Scalars(tag)] == [0, 1]
    lrs = [e.value for e in ea.Scalars("train/lr")]
    assert lrs == pytest.approx([0.05, 0.05])
    for name in ("last.ckpt", "best.ckpt"):
        state = torch.load(out / name, weights_only=True)
        for key in ("model", "optimizer", "iteration", "rng", "config"):
            assert key in state, (name, key)
    assert torch.load(out / "last.ckpt", weights_only=True)["iteration"] == 2


def test_multirun_sweep(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    proc = run_train(
        ["-m", "optim.max_iterations=1", "loss.c2=0.1,0.2", *SHRINK, f"hydra.sweep.dir={sweep}"]
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    for job in ("0", "1"):
        state = load_checkpoint(sweep / job / "last.ckpt")
        assert state["iteration"] == 1
    assert "c2: 0.2" in load_checkpoint(sweep / "1" / "last.ckpt")["config"]


def test_resume_is_bit_identical(tmp_path: Path) -> None:
    base = ["vehicle=otter", *SHRINK]
    full = train(compose_config("train", [*base, "optim.max_iterations=3"]), tmp_path / "full")
    half = train(compose_config("train", [*base, "optim.max_iterations=1"]), tmp_path / "half")
    assert half.iterations == 1
    rest = train(
        compose_config(
            "train", [*base, "optim.max_iterations=3", f"resume={tmp_path / 'half' / 'last.ckpt'}"]
        ),
        tmp_path / "rest",
    )
    assert rest.iterations == 3
    a = torch.load(tmp_path / "full" / "last.ckpt", weights_only=True)
    b = torch.load(tmp_path / "rest" / "last.ckpt", weights_only=True)
    assert a["iteration"] == b["iteration"] == 3
    for key, value in a["model"].items():
        assert torch.equal(value, b["model"][key]), key
    assert full.metrics["loss/total"] == rest.metrics["loss/total"]


def test_sigint_writes_a_usable_checkpoint(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "train.py", *SHRINK, f"hydra.run.dir={out}"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    deadline = time.time() + 300
    while not (out / "last.ckpt").exists() and time.time() < deadline:
        time.sleep(0.2)
    assert (out / "last.ckpt").exists()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-3000:]
    assert "Traceback" not in err
    state = load_checkpoint(out / "last.ckpt")
    assert 1 <= state["iteration"] < 130
    resumed = run_train(
        [
            *SHRINK,
            f"optim.max_iterations={state['iteration'] + 1}",
            f"resume={out / 'last.ckpt'}",
            f"hydra.run.dir={tmp_path / 'resumed'}",
        ]
    )
    assert resumed.returncode == 0, resumed.stderr[-3000:]


class _Exploit:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (os.system, (f"touch {self.marker}",))


def test_pickle_that_runs_code_is_refused(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    bad = tmp_path / "evil.ckpt"
    torch.save({"format": "safeguard_nn.checkpoint/1", "model": _Exploit(marker)}, bad)
    with pytest.raises(CheckpointError, match="refused"):
        load_checkpoint(bad)
    assert not marker.exists()
    proc = run_train([*SHRINK, f"resume={bad}", f"hydra.run.dir={tmp_path / 'r'}"])
    assert proc.returncode == 2
    assert "refused" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not marker.exists()
    with open(bad, "wb") as f:  # a raw pickle (not a torch zip file) is refused too
        pickle.dump(_Exploit(marker), f)
    with pytest.raises(CheckpointError):
        load_checkpoint(bad)
    assert not marker.exists()


def test_truncated_and_foreign_checkpoints(tmp_path: Path) -> None:
    good = tmp_path / "good.ckpt"
    save_checkpoint(good, {"format": "safeguard_nn.checkpoint/1", "model": {}, "iteration": 0})
    data = good.read_bytes()
    (tmp_path / "trunc.ckpt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated"):
        load_checkpoint(tmp_path / "trunc.ckpt")
    torch.save({"state_dict": {}}, tmp_path / "foreign.ckpt")
    with pytest.raises(CheckpointError, match="not a safeguard_nn checkpoint"):
        load_checkpoint(tmp_path / "foreign.ckpt")
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "missing.ckpt")


def test_non_finite_loss_stops_with_location(tmp_path: Path) -> None:
    base = [*SHRINK, "optim.max_iterations=1"]
    train(compose_config("train", base), tmp_path / "a")
    state = torch.load(tmp_path / "a" / "last.ckpt", weights_only=True)
    state["model"]["net.0.bias"][:] = float("nan")
    save_checkpoint(tmp_path / "nan.ckpt", state)
    cfg = compose_config(
        "train", [*SHRINK, "optim.max_iterations=2", f"resume={tmp_path / 'nan.ckpt'}"]
    )
    with pytest.raises(TrainingError, match=r"iteration 1.*scenario \d+ at t = "):
        train(cfg, tmp_path / "b")
    assert not (tmp_path / "b" / "last.ckpt").exists()


def test_comparison_scores_learned_and_tanh(tmp_path: Path) -> None:
    from safeguard_nn.studies.tanh_grid import compare

    cfg = compose_config("train", [*SHRINK, "optim.max_iterations=1"])
    train(cfg, tmp_path)
    rows = compare(cfg, str(tmp_path / "last.ckpt"), [3.0, 6.0])
    assert [r["variant"] for r in rows] == ["learned", "tanh a=3", "tanh a=6"]
    # independent check of one row: the loss recomputed with the library's loss on tanh(B/3)
    from safeguard_nn.assembly.build import a_min_time, build_loss_weights, build_setup
    from safeguard_nn.saturation.laws import TanhSaturation
    from safeguard_nn.scoring.loss import evaluate_loss

    # the same law under the Otter safeguard's floor
    sat = TanhSaturation(3.0, a_min_time(cfg), cfg.safeguard.floor)
    _, lb = evaluate_loss(build_setup(cfg, saturation=sat), build_loss_weights(cfg))
    assert rows[1]["loss_total"] == pytest.approx(float(lb.total), rel=1e-12)
    assert rows[2]["min_clearance_m"] >= rows[1]["min_clearance_m"]
