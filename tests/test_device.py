"""The ``device`` key (issue 20): resolution, validation, and that every tensor of a simulation
follows the device of the closed loop.

No GPU is needed: the run-time check moves a closed loop built on the host to PyTorch's ``meta``
device and runs its right-hand side, a few rk4 steps, the trajectory, the loss and its gradient
there. An op that mixes a meta tensor with one created on the CPU (a factory call without
``device=``, ``torch.from_numpy``, a ``.cpu()``, a table left behind by ``.to``) raises, exactly
as it would on CUDA (where only 0-dim CPU tensors may mix; meta allows none).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch
import torch.fx.experimental._config as fx_config
from torch import Tensor

from safeguard_nn.assembly.build import build_loss_weights, build_setup, uses_fused
from safeguard_nn.common.device import resolve_device
from safeguard_nn.errors import ConfigError
from safeguard_nn.geometry.obstacles import clearance
from safeguard_nn.scoring.loss import closed_loop_loss
from safeguard_nn.training.trainer import train
from tests.hydra_config import SHRINK, compose_config

ROOT = Path(__file__).resolve().parents[1]
META = torch.device("meta")


def test_resolve_device() -> None:
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device(" cpu ") == torch.device("cpu")
    for bad in ("gpu", "cpu:1", "tpu", "cuda:x", ""):
        with pytest.raises(ValueError, match="cpu, cuda, cuda:N or auto"):
            resolve_device(bad)


def test_auto_and_cuda_follow_availability(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu")
    with pytest.raises(ValueError, match="is_available"):
        resolve_device("cuda")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    assert resolve_device("auto") == torch.device("cuda")
    assert resolve_device("cuda:1") == torch.device("cuda", 1)
    with pytest.raises(ValueError, match="GPU 2 asked for, 2 present"):
        resolve_device("cuda:2")


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message of a CPU-only machine")
def test_cuda_without_a_gpu_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"device=cuda: torch\.cuda\.is_available"):
        compose_config("train", ["device=cuda"])


def test_fused_engine_is_chosen_only_on_the_cpu(monkeypatch: pytest.MonkeyPatch) -> None:
    assert uses_fused(compose_config("train", []))
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert not uses_fused(compose_config("train", ["device=cuda"]))
    assert not uses_fused(compose_config("train", ["device=auto"]))


def _meta_run(overrides: list[str]) -> None:
    """Build on the host, move to meta, run the closed loop, the loss and the backward there."""
    cfg = compose_config(
        "train", [*SHRINK, "sim.engine=torchdiffeq", "saturation=neural", *overrides]
    )
    setup = build_setup(cfg)
    system = setup.system.to(META)
    moving = setup.scenarios.velocity_if_moving  # reads values: on the host
    w = None if moving is None else moving.to(META)
    x0, t, sc = setup.x0.to(META), setup.t.to(META), setup.scenarios.to(device=META)
    for name, tensor in [*system.named_parameters(), *system.named_buffers()]:
        assert tensor.device == META, name
    for name, value in vars(system).items():  # the tables that are plain attributes
        if isinstance(value, Tensor):
            assert value.device == META, name
    assert system.path.start.device == META
    h = float(cfg.sim.step_s)
    xs, x = [x0], x0
    for k in range(3):  # classical rk4, by hand: torchdiffeq's own checks read values
        tk = t[0] + k * h
        k1 = system(tk, x)
        k2 = system(tk + h / 2, x + h / 2 * k1)
        k3 = system(tk + h / 2, x + h / 2 * k2)
        k4 = system(tk + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x)
    assert x.device == META
    _, rec = system.forward_with_record(t[0], x0)
    assert rec.device == META
    traj = system.trajectory(t[:4], torch.stack(xs))
    for name in ("p", "B", "sigma", "eps", "turn_rate", "course_cmd"):
        assert getattr(traj, name).device == META, name
    lb = closed_loop_loss(traj, build_loss_weights(cfg), sc.obstacles, w)
    lb.total.backward()
    grads = [p.grad for p in system.parameters() if p.requires_grad]
    assert grads and all(g is not None and g.device == META for g in grads)
    clear = clearance(traj.p.detach(), sc.obstacles, w, traj.t)
    assert clear.device == META


@pytest.mark.parametrize(
    "overrides",
    [
        ["vehicle=unicycle"],
        ["vehicle=unicycle", "scenario=random_encounters", "scenario.count=6",
         "scenario.moving_share=1.0", "safeguard.side=colreg", "saturation.inputs=moving"],
        ["vehicle=otter"],
        ["vehicle=otter", "vehicle/actuators=propellers", "scenario=paper_train_current"],
        ["vehicle=otter", "scenario=random_encounters", "scenario.count=6",
         "scenario.moving_share=0.5", "scenario.current_speed_max=0.3"],
    ],
    ids=["unicycle", "unicycle-moving-colreg", "otter", "otter-propellers-current",
         "otter-moving-current"],
)  # fmt: skip
def test_every_run_time_tensor_follows_the_device(overrides: list[str]) -> None:
    # The Otter's velocity-obstacle filter (its default with moving targets) searches only the
    # rows that need it (torch.nonzero), which has no value on meta: there every row is taken
    # to need it, so the whole search runs.
    with fx_config.patch(meta_nonzero_assume_all_nonzero=True):
        _meta_run(overrides)


#: Where the package may name a device: the device module itself. Everything else follows its
#: inputs, or moves results to HOST (the one host constant) at the edges.
_DEVICE_LITERAL = re.compile(
    r"""device\s*=\s*["']|torch\.device\(\s*["']|\.cuda\(|\.to\(\s*["'](cpu|cuda)"""
)


def test_no_hard_coded_device_in_the_library() -> None:
    allowed = {ROOT / "safeguard_nn" / "common" / "device.py"}
    hits = [
        f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
        for path in sorted((ROOT / "safeguard_nn").rglob("*.py"))
        if path not in allowed
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if _DEVICE_LITERAL.search(line)
    ]
    assert not hits, "\n".join(hits)


def test_auto_on_a_machine_without_a_gpu_equals_cpu(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    states = {}
    for device in ("cpu", "auto"):
        cfg = compose_config(
            "train",
            [*SHRINK, "vehicle=unicycle", "optim.max_iterations=2", "logger=none",
             f"device={device}"],
        )  # fmt: skip
        result = train(cfg, tmp_path / device)
        assert result.status == "completed"
        states[device] = torch.load(tmp_path / device / "last.ckpt", weights_only=True)
    for key, value in states["cpu"]["model"].items():
        assert torch.equal(value, states["auto"]["model"][key]), key
    timing = {"train/iteration_s"}
    cpu, auto = (
        {k: v for k, v in states[d]["metrics"].items() if k not in timing} for d in ("cpu", "auto")
    )
    assert cpu == auto
    assert states["cpu"]["optimizer"]["state"][0]["exp_avg"].equal(
        states["auto"]["optimizer"]["state"][0]["exp_avg"]
    )
