"""The steps of one training iteration of :func:`safeguard_nn.training.trainer.train`: resume,
the iteration's draw, the simulated loss with its guards, the backward pass, the metrics and the
checkpoints. Every rank runs them; the sums over the ranks go through
:class:`~safeguard_nn.training.distributed.World`."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from safeguard_nn.assembly.schedule import redraw
from safeguard_nn.common.rng import rng_state, set_rng_state
from safeguard_nn.config.schema import TrainConfig
from safeguard_nn.errors import CheckpointError, SimulationError, TrainingError
from safeguard_nn.geometry.obstacles import entered
from safeguard_nn.saturation.checkpoint import (
    FORMAT,
    load_checkpoint,
    saturation_spec,
    save_checkpoint,
)
from safeguard_nn.saturation.laws import NeuralSaturation
from safeguard_nn.scenarios.currents import random_currents
from safeguard_nn.scoring.loss import LossBreakdown, evaluate_loss
from safeguard_nn.sim.guards import check_trajectory
from safeguard_nn.sim.setup import apply_current
from safeguard_nn.training.distributed import World
from safeguard_nn.vehicles.trajectory import Trajectory

__all__ = [
    "Checkpoints",
    "backward",
    "guard",
    "iteration_metrics",
    "locate_nonfinite",
    "loss_parts",
    "redraw_batch",
    "resume",
    "simulated_loss",
]

log = logging.getLogger(__name__)


def locate_nonfinite(traj: Trajectory) -> str:
    bad = ~torch.isfinite(traj.x.detach()).all(dim=-1)
    if not bool(bad.any()):
        return "the states are finite; the loss or gradient overflowed"
    k, s = (int(i) for i in torch.nonzero(bad)[0])
    return f"first non-finite state in scenario {s} at t = {float(traj.t[k]):.3f} s"


def guard(
    world: World, it: int, run_dir: Path, check: Callable[..., object], *args: Any, **kw: Any
) -> None:
    """Run a guard of :mod:`safeguard_nn.sim.guards`; its failure on any rank stops the
    training on every rank (:meth:`World.first_failure`)."""
    message, cause = None, None
    try:
        check(*args, **kw)
    except SimulationError as err:
        message, cause = str(err), err
    failure = world.first_failure(message)
    if failure is not None:
        raise TrainingError(
            f"iteration {it}: {failure}; the last good checkpoint is {run_dir / 'last.ckpt'}"
        ) from cause


def loss_parts(world: World, lb: LossBreakdown, fixed: int) -> dict[str, float]:
    """The loss parts of the whole batch: this rank's sums, summed over the ranks (the
    fractions weighted by each rank's samples); ``fixed``: how many of this rank's scenarios
    belong to the fixed part of a redrawn set (``loss/fixed_part``)."""
    per = (lb.per_scenario if lb.encounter is None else lb.encounter.per_scenario).detach()
    local = {
        "loss/total": float(lb.total.detach()),
        "loss/paper_total": float(lb.per_scenario.detach().sum()),
        "loss/cross_track": float(lb.cross_track.detach().sum()),
        "loss/turn_rate": float(lb.turn_rate.detach().sum()),
        "loss/entry": float(lb.entry.detach().sum()),
        "loss/penalised_fraction": float(lb.penalised_fraction),
        "loss/evasive_fraction": float(lb.evasive_fraction),
        "loss/fixed_part": float(per[: max(fixed, 0)].sum()),
    }
    if lb.encounter is not None:  # loss.kind=encounter: what the total is made of
        e = lb.encounter
        for name in ("cross_track", "turn_rate", "cpa", "apparent"):
            local[f"objective/{name}"] = float(getattr(e, name).detach().sum())
    if not world.distributed:
        return local
    n = float(per.numel())  # the fractions' weights: this rank's scenarios (same N everywhere)
    keys = list(local)
    values = [local[k] * n if k.endswith("_fraction") else local[k] for k in keys]
    *sums, total_n = world.sum([*values, n])
    summed = dict(zip(keys, sums, strict=True))
    for k in keys:
        if k.endswith("_fraction"):
            summed[k] /= total_n
    return summed


def resume(cfg: TrainConfig, sat: NeuralSaturation, optimizer: Any) -> tuple[int, float]:
    """Load ``cfg.resume`` into ``sat``, ``optimizer`` and the RNGs: (iteration, best loss)."""
    state = load_checkpoint(str(cfg.resume))
    if "optimizer" not in state:
        raise CheckpointError(f"{cfg.resume} has no optimizer state: not a training checkpoint")
    # before issue 19: the paper's inputs; before issue 30: the speed floor, the logistic map
    old = {"inputs": "paper", "floor": "speed", "output": "logistic", "init_a_m": 2.0}
    stored = {**old, **state["saturation"]}
    if stored != saturation_spec(sat):
        raise CheckpointError(
            f"checkpoint {cfg.resume} holds saturation {state['saturation']}, "
            f"but the config asks for {saturation_spec(sat)}"
        )
    sat.load_state_dict(state["model"])
    optimizer.load_state_dict(state["optimizer"])
    set_rng_state(state["rng"])
    start, best = int(state["iteration"]), float(state.get("best_loss", math.inf))
    log.info("resumed from %s at iteration %d", cfg.resume, start)
    return start, best


@dataclass(frozen=True)
class Checkpoints:
    """Writes the training checkpoints of one run (rank 0 only: every rank holds the same
    numbers)."""

    run_dir: Path
    world: World
    sat: NeuralSaturation
    optimizer: Any
    config_yaml: str

    def write(
        self,
        name: str,
        model: dict[str, Any],
        iteration: int,
        metrics: dict[str, float],
        best: float,
    ) -> None:
        if not self.world.is_main:
            return
        save_checkpoint(
            self.run_dir / name,
            {
                "format": FORMAT,
                "model": model,
                "saturation": saturation_spec(self.sat),
                "optimizer": self.optimizer.state_dict(),
                "iteration": iteration,
                "rng": rng_state(),
                "config": self.config_yaml,
                "metrics": metrics,
                "best_loss": best,
            },
        )


def simulated_loss(
    setup: Any,
    weights: Any,
    vehicle: str,
    world: World,
    it: int,
    run_dir: Path,
    seen: set[str],
    fixed: int,
) -> tuple[Any, Any, dict[str, float]]:
    """Simulate the batch and its loss (25)–(28), run the trajectory guards, and sum the loss
    parts over the ranks (``fixed``: this rank's rows of the part every draw keeps); a
    non-finite loss raises :class:`TrainingError`."""
    sc = setup.scenarios
    traj, lb = evaluate_loss(setup, weights)
    guard(
        world,
        it,
        run_dir,
        check_trajectory,
        traj,
        sc.obstacles,
        sc.labels,
        vehicle,
        seen=seen,
        obstacle_velocity=sc.velocity_if_moving,
    )
    parts = loss_parts(world, lb, fixed)
    if not math.isfinite(parts["loss/total"]):
        raise TrainingError(
            f"non-finite loss at iteration {it}: {locate_nonfinite(traj)}; "
            f"the last good checkpoint is {run_dir / 'last.ckpt'}"
        )
    return traj, lb, parts


def redraw_batch(
    setup: Any,
    it: int,
    randomised: tuple[float, int] | None,
    schedule: Any,
    world: World,
    share: range,
    batch: int,
) -> None:
    """The iteration's draw of currents (``scenario.randomise_current``) and of encounters
    (``scenario=mixed_train``) into ``setup``: the whole batch's draw, this rank's rows."""
    if randomised is not None:
        drawn = random_currents(batch, *randomised, it, setup.x0.dtype)
        apply_current(setup, drawn[share.start : share.stop])
    if schedule is not None:
        draw = schedule.draw(it)
        redraw(setup, draw.subset(list(share)) if world.distributed else draw)


def backward(
    total: Tensor,
    loss: float,
    sat: NeuralSaturation,
    world: World,
    grad_clip: float | None,
    it: int,
    run_dir: Path,
) -> float:
    """Backpropagate this rank's ``total``, sum the ranks' gradients, check and clip them: the
    norm before clipping (``loss``, the whole batch's, for the message)."""
    total.backward()
    world.sum_gradients(list(sat.parameters()))
    grads = [p.grad for p in sat.parameters() if p.grad is not None]
    grad_norm = float(torch.linalg.vector_norm(torch.stack([g.norm() for g in grads])))
    if not math.isfinite(grad_norm):
        raise TrainingError(
            f"non-finite gradient at iteration {it} (loss {loss:.6g}); "
            f"the last good checkpoint is {run_dir / 'last.ckpt'}"
        )
    if grad_clip is not None:
        torch.nn.utils.clip_grad_norm_(sat.parameters(), float(grad_clip))
    return grad_norm


def iteration_metrics(
    setup: Any,
    traj: Any,
    parts: dict[str, float],
    train: dict[str, float],
    world: World,
    batch: int,
    randomised: bool,
) -> dict[str, float]:
    """The loss parts (all ranks), the clearance and entries of the batch, the ``train``
    figures and, with random currents, their mean speed."""
    clear = setup.scenarios.clearance(traj.p.detach(), traj.t).min(dim=0).values
    metrics = {
        **{k: v for k, v in parts.items() if k != "loss/fixed_part"},
        "safety/min_clearance_m": world.min(float(clear.min())),
        "safety/entered": world.sum([float(entered(clear).sum())])[0],
        **train,
    }
    if randomised:
        speeds = setup.scenarios.current.norm(dim=-1)
        mean = float(speeds.mean())
        if world.distributed:
            mean = world.sum([float(speeds.sum())])[0] / batch
        metrics["scenario/current_mean_speed_mps"] = mean
    return metrics
