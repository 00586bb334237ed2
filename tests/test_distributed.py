"""Multi-process training (issue 20): ``torchrun --nproc_per_node 2 train.py`` splits the
scenario batch, sums the gradients, writes from rank 0 and resumes.

The reference is the single-process run of the same config: the loss (28) is a sum over
scenarios, so the loss and its gradient of one iteration must equal the single-process ones up
to the order of floating-point sums (asserted to 1e-10 relative). The gradient is read from the
checkpoint's Adam state: after the first step ``exp_avg`` = (1 − β₁)·g exactly, and
``exp_avg_sq`` = (1 − β₂)·g².
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from safeguard_nn.errors import ConfigError
from safeguard_nn.training.distributed import World, join_world, shares
from tests.hydra_config import SHRINK

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 240


def test_shares_split_contiguously_like_array_split() -> None:
    assert [(r.start, r.stop) for r in shares(81, 2)] == [(0, 41), (41, 81)]
    assert [len(r) for r in shares(10, 4)] == [3, 3, 2, 2]
    assert [len(r) for r in shares(1, 2)] == [1, 0]
    assert World(1, 2).describe(81) == (
        "world size 2: rank 0 simulates scenarios 0–40, rank 1 simulates scenarios 41–80"
    )


def test_a_plain_run_is_the_single_process_world() -> None:
    world = join_world(torch.device("cpu"), env={})
    assert (world.rank, world.size, world.distributed) == (0, 1, False)
    assert world.sum([1.5, 2.0]) == [1.5, 2.0]
    assert world.first_failure(None) is None
    assert world.first_failure("boom") == "boom"


def test_cuda_n_under_torchrun_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="use device=cuda"):
        join_world(torch.device("cuda", 1), env={"WORLD_SIZE": "2", "RANK": "0"})


def _train(run_dir: Path, overrides: list[str], processes: int) -> str:
    """``python train.py`` (1) or ``torchrun --standalone --nproc_per_node N train.py``."""
    launcher = (
        [sys.executable, "train.py"]
        if processes == 1
        else [
            sys.executable, "-m", "torch.distributed.run", "--standalone",
            f"--nproc_per_node={processes}", "train.py",
        ]
    )  # fmt: skip
    args = [*SHRINK, "logger.tensorboard=false", "torch_threads=1", *overrides]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "1"}
    env.pop("WORLD_SIZE", None)
    proc = subprocess.run(
        [*launcher, *args, f"hydra.run.dir={run_dir}"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc.stdout + proc.stderr


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).norm() / b.norm())


CASES = {
    "unicycle-paper": ["vehicle=unicycle"],
    "otter-mixed": ["vehicle=otter", "scenario=mixed_train", "scenario.count=5"],
    "otter-random-current": ["vehicle=otter", "experiment=current_training"],
}


@pytest.mark.parametrize(
    "case",
    [
        pytest.param("unicycle-paper", marks=pytest.mark.slow),  # the resumed test's loop
        "otter-mixed",  # the paper set plus a set redrawn every iteration (each rank draws it)
        pytest.param("otter-random-current", marks=pytest.mark.slow),  # the same path, currents
    ],
)
def test_two_processes_give_the_single_process_loss_and_gradient(case: str, tmp_path: Path) -> None:
    overrides = [*CASES[case], "optim.max_iterations=1"]
    out = _train(tmp_path / "two", overrides, 2)
    _train(tmp_path / "one", overrides, 1)
    two, one = (torch.load(tmp_path / d / "last.ckpt", weights_only=True) for d in ("two", "one"))
    for key in ("loss/total", "loss/cross_track", "loss/turn_rate", "train/grad_norm"):
        assert two["metrics"][key] == pytest.approx(one["metrics"][key], rel=1e-10), key
    if case == "otter-mixed":
        assert two["metrics"]["loss/fixed_part"] == pytest.approx(
            one["metrics"]["loss/fixed_part"], rel=1e-10
        )
    for key in ("safety/min_clearance_m", "safety/entered"):
        assert two["metrics"][key] == pytest.approx(one["metrics"][key], rel=1e-10), key
    for key in ("loss/evasive_fraction", "loss/penalised_fraction"):  # count / n in float32
        assert two["metrics"][key] == pytest.approx(one["metrics"][key], rel=1e-6), key
    adam_two, adam_one = two["optimizer"]["state"], one["optimizer"]["state"]
    assert adam_two.keys() == adam_one.keys()
    for i in adam_one:
        assert _rel(adam_two[i]["exp_avg"], adam_one[i]["exp_avg"]) <= 1e-10
        assert _rel(adam_two[i]["exp_avg_sq"], adam_one[i]["exp_avg_sq"]) <= 1e-10
    log = (tmp_path / "two" / "train.log").read_text()
    assert "world size 2: rank 0 simulates scenarios 0–" in log
    assert (tmp_path / "two" / "train_rank1.log").is_file()  # rank 1 keeps its own log
    assert "(this is rank 1)" in out
    assert not (tmp_path / "two" / "tensorboard").exists()  # logger.tensorboard=false


def test_a_resumed_two_process_run_matches_an_uninterrupted_one(tmp_path: Path) -> None:
    base = ["vehicle=unicycle", "optim.phases=[{lr: 0.001, iterations: 3}]"]
    _train(tmp_path / "whole", [*base, "logger.tensorboard=true"], 2)
    _train(tmp_path / "first", [*base, "optim.max_iterations=1"], 2)
    _train(tmp_path / "rest", [*base, f"resume={tmp_path / 'first' / 'last.ckpt'}"], 2)
    whole, rest = (
        torch.load(tmp_path / d / "last.ckpt", weights_only=True) for d in ("whole", "rest")
    )
    assert whole["iteration"] == rest["iteration"] == 3
    for key, value in whole["model"].items():
        assert torch.equal(value, rest["model"][key]), key
    assert whole["best_loss"] == rest["best_loss"]
    events = list((tmp_path / "whole" / "tensorboard").rglob("events.out.tfevents.*"))
    pids = {e.name.split(".")[-2] for e in events}  # events.out.tfevents.TIME.HOST.PID.N
    assert events and len(pids) == 1  # TensorBoard from one process: rank 0
